//! The search for a schedule: II = bound, bound + step, ... (then doubling steps and a
//! bisection back, see [`search`]) and at each II the steps in
//! order, place -> rebalance -> allocate ([`settle`]). The placer ([`super::modulo`])
//! chooses times and banks, the rebalancer ([`super::rebalance`]) moves values between
//! banks for registers, and the allocator ([`crate::regalloc`]) sees only lifetimes
//! ([`Lives`], a [`Lifetimes`]). When an II is refused for a lifetime longer than II, the
//! same II is tried with the kernel unrolled (modulo variable expansion: placed with long
//! lifetimes, then [`regalloc::mve`]), in the one block marked for it below.

use std::cell::{Cell, RefCell};
use std::collections::BTreeMap;

use texshade_vm::ScalarOp;

use super::bounds::{self, Bounds};
use super::copies::{Augmented, Plan};
use super::{
    check_stage, modulo, rebalance, Arrival, Bundle, Origin, OutputTransfer, Preload, PreloadValue,
    SchedError, Schedule, ScheduledOp,
};
use crate::machine::Machine;
use crate::regalloc::{self, AllocError, Allocation, Lifetimes};
use crate::scalar::{Operand, ScalarStage, Value};
use crate::timing::{Resource, Timing};

/// Schedule a stage: the best overlapped schedule the heuristics find, allocated and
/// ready for the verifier.
pub fn schedule(stage: &ScalarStage, machine: &Machine) -> Result<Schedule, SchedError> {
    search(stage, machine, None, expansion_enabled())
}

/// [`schedule`] without modulo variable expansion: II raised for lifetimes that copies
/// cannot split, as before expansion existed (the yardstick of its tests).
pub fn schedule_without_expansion(
    stage: &ScalarStage,
    machine: &Machine,
) -> Result<Schedule, SchedError> {
    search(stage, machine, None, false)
}

/// Where [`schedule`] settles before its final register allocation: the stage with the
/// copies it added, the placer's timing (before the rebalancer moves values between
/// banks) and II. For timing placement and allocation apart (`benches/stages.rs`,
/// `allocate/`).
#[derive(Clone)]
pub struct Placement {
    aug: Augmented,
    timing: Timing,
    ii: u32,
    /// Placed with long lifetimes, for modulo variable expansion.
    expanded: bool,
}

impl Placement {
    pub fn ii(&self) -> u32 {
        self.ii
    }

    /// The allocation [`schedule`] ends with: rebalance the banks (which moves values in
    /// the timing, hence by value: clone a placement to allocate it again), then a
    /// register for every value.
    pub fn allocate(mut self, machine: &Machine) -> Result<Allocation<Value>, AllocError> {
        if self.expanded {
            // Copy 0's registers; `used` counts every copy's.
            rebalance::rebalance(&self.aug.stage, machine, &mut self.timing, self.ii);
            let lives = Lives::new(&self.aug.stage, &self.timing, self.ii);
            return regalloc::mve::allocate_expanded(&lives, machine).map(|e| e.copy(0));
        }
        self.settle(machine).map(|(regs, _)| regs)
    }

    /// The steps after placement, in order: rebalance the banks for registers, then
    /// allocate; the allocation knows what kept it above MaxLive + 1.
    fn settle(
        &mut self,
        machine: &Machine,
    ) -> Result<(Allocation<Value>, Option<Resource>), AllocError> {
        let blocked = rebalance::rebalance(&self.aug.stage, machine, &mut self.timing, self.ii);
        let lives = Lives::new(&self.aug.stage, &self.timing, self.ii);
        let regs = regalloc::allocate(&lives, machine)?;
        let held = if regs.used <= regs.max_live + 1 {
            None
        } else if regs.bank_peaks > regs.max_live + 1 {
            // The banks' peaks do not line up: the ports kept values where they are.
            Some(blocked.unwrap_or(Resource::ReadPorts))
        } else {
            // Lifetimes wrap around the II circle and do not pack into that many registers.
            Some(Resource::Registers)
        };
        Ok((regs, held))
    }
}

/// A timing as the allocator sees it: each value's bank and lifetime, the preloads.
struct Lives<'a> {
    timing: &'a Timing,
    ii: u32,
    preloads: Vec<Value>,
}

impl<'a> Lives<'a> {
    fn new(stage: &ScalarStage, timing: &'a Timing, ii: u32) -> Lives<'a> {
        let preloads = modulo::preload_values(stage)
            .into_iter()
            .map(|o| timing.values.of(o))
            .collect();
        Lives {
            timing,
            ii,
            preloads,
        }
    }
}

impl Lifetimes for Lives<'_> {
    type Value = Value;

    fn ii(&self) -> u32 {
        self.ii
    }

    fn values(&self) -> usize {
        self.timing.values.len()
    }

    fn permanent(&self) -> &[Value] {
        &self.preloads
    }

    fn lifetime(&self, v: Value) -> Option<(u32, u32)> {
        let land = self.timing.land[v]?;
        Some((land, self.timing.last_read[v].unwrap_or(land).max(land)))
    }

    fn bank(&self, v: Value) -> u8 {
        self.timing.bank[v].unwrap_or(0)
    }

    fn describe(&self, v: Value) -> String {
        self.timing.values.operand(v).to_string()
    }
}

/// [`schedule`]'s search, keeping the placement it ends with.
pub fn placement(stage: &ScalarStage, machine: &Machine) -> Result<Placement, SchedError> {
    let mut kept = None;
    search(stage, machine, Some(&mut kept), expansion_enabled())?;
    kept.ok_or_else(|| SchedError::DoesNotFit {
        reason: "the search ended without a placement".into(),
    })
}

/// What one schedule search holds for all its IIs.
struct Search<'a> {
    stage: &'a ScalarStage,
    machine: &'a Machine,
    bounds: Bounds,
    /// Clash fixes found for the list schedule hold at every II; lifetime splits are
    /// made per II.
    base: Plan,
    memo: modulo::PreloadMemo,
    /// Placements left for backing up (bus spread, late inputs, early nodes) in this
    /// whole search: each is a whole placement, and a stage whose II is raised far
    /// would otherwise pay them at every II tried.
    retries: Cell<u32>,
    /// The placement variant tried ([`modulo::Options::variant`]; see [`Search::varied`]).
    variant: Cell<u32>,
    /// Variants left for this whole search (see [`VARIED_OPS`]).
    variants_left: Cell<u32>,
    /// Whether a placement that fails for a node's result living longer than II places
    /// that node later and tries again ([`modulo::Failure::late_node`]; see
    /// [`Search::varied`]).
    delaying: Cell<bool>,
    /// Whether a placement longer than the bound is placed again with the items that
    /// slipped on its critical path pinned where they were ready ([`slipped`]).
    pinning: Cell<bool>,
    /// Whether a placement longer than the bound is placed again with the input its
    /// critical path starts from first on the bus, the inputs as high after it.
    leading: Cell<bool>,
    /// Modulo variable expansion: whether to try it, and the last II at which it was
    /// tried and refused, and why.
    expansion: bool,
    expansion_refused: &'a RefCell<Option<(u32, String)>>,
}

/// Why one II did not give a schedule.
enum Refused {
    Place(modulo::Failure),
    Allocate(AllocError),
}

impl Refused {
    fn resource(&self) -> Resource {
        match self {
            Refused::Place(f) => f.resource,
            Refused::Allocate(_) => Resource::Registers,
        }
    }
}

impl Search<'_> {
    /// Place the stage at `ii` (`None`: the list schedule) with the copies it calls for.
    fn place(&self, ii: Option<u32>, plan: &mut Plan) -> Result<Placement, modulo::Failure> {
        let (aug, timing) = attempt(self, ii, plan, false)?;
        Ok(Placement {
            aug,
            timing,
            ii: ii.unwrap_or(0),
            expanded: false,
        })
    }

    /// The steps at one II, in order: place (unless `placed` already is), rebalance,
    /// allocate; then the schedule. With `keep`, the placement is copied there before
    /// it is allocated.
    fn sequence(
        &self,
        ii: u32,
        placed: Option<Placement>,
        keep: &mut Option<&mut Option<Placement>>,
        raised_by: Option<Resource>,
    ) -> Result<Schedule, Refused> {
        let fresh = placed.is_none();
        let mut p = match placed {
            Some(p) => p,
            None => match self.place(Some(ii), &mut self.base.clone()) {
                Ok(p) => p,
                Err(f) => return self.or_expanded(fresh, ii, Refused::Place(f), keep, raised_by),
            },
        };
        p.ii = ii;
        if let Some(k) = keep {
            **k = Some(p.clone());
        }
        let regs = match p.settle(self.machine) {
            Ok(regs) => regs,
            Err(e) => return self.or_expanded(fresh, ii, Refused::Allocate(e), keep, raised_by),
        };
        Ok(build(
            self.stage,
            &p.aug,
            self.machine,
            &self.bounds,
            &p.timing,
            &regs,
            ii,
            raised_by,
        ))
    }
}

/// Modulo variable expansion, the search's step after a refusal for lifetimes (see
/// [`crate::regalloc::mve`] and `unroll.rs`): the one hook of this file.
impl Search<'_> {
    /// `refused` at `ii`, or, when it was for a lifetime longer than II and the
    /// placement was fresh, the schedule with the kernel unrolled.
    fn or_expanded(
        &self,
        fresh: bool,
        ii: u32,
        refused: Refused,
        keep: &mut Option<&mut Option<Placement>>,
        raised_by: Option<Resource>,
    ) -> Result<Schedule, Refused> {
        let for_lifetimes = match &refused {
            Refused::Place(f) => f.resource == Resource::Registers,
            Refused::Allocate(e) => matches!(e, AllocError::Lifetime { .. }),
        };
        if !fresh || !for_lifetimes || !self.expansion || self.delaying.get() {
            return Err(refused);
        }
        match self.expanded(ii, keep, raised_by) {
            Ok(s) => Ok(s),
            Err(why) => {
                *self.expansion_refused.borrow_mut() = Some((ii, why));
                Err(refused)
            }
        }
    }

    /// Place at `ii` letting values outlive II, then check the reads with a register
    /// per fragment, rebalance, allocate `k` copies and build each.
    /// With `keep`, the placement is copied there before it is allocated.
    fn expanded(
        &self,
        ii: u32,
        keep: &mut Option<&mut Option<Placement>>,
        raised_by: Option<Resource>,
    ) -> Result<Schedule, String> {
        let mut plan = self.base.clone();
        // Backing up has a budget of its own here (the plain attempts may have spent the
        // search's).
        let left = self.retries.replace(MAX_RETRIES);
        let placed = attempt(self, Some(ii), &mut plan, true);
        self.retries.set(left);
        let (aug, mut timing) =
            placed.map_err(|f| format!("placing with long lifetimes: {}", f.reason))?;
        if let Some(k) = keep {
            **k = Some(Placement {
                aug: aug.clone(),
                timing: timing.clone(),
                ii,
                expanded: true,
            });
        }
        rebalance::rebalance(&aug.stage, self.machine, &mut timing, ii);
        super::unroll::reads_fit(&aug.stage, &timing, ii, self.machine)?;
        let lives = Lives::new(&aug.stage, &timing, ii);
        let e =
            regalloc::mve::allocate_expanded(&lives, self.machine).map_err(|e| e.to_string())?;
        let held = (e.used > e.max_live + 1).then_some(Resource::Registers);
        let copies = (0..e.unroll)
            .map(|j| {
                let regs = (e.copy(j), held);
                build(
                    self.stage,
                    &aug,
                    self.machine,
                    &self.bounds,
                    &timing,
                    &regs,
                    ii,
                    raised_by,
                )
            })
            .collect();
        Schedule::expanded(copies).ok_or_else(|| "no copy of the kernel".to_string())
    }
}

/// Modulo variable expansion is on unless the environment says `TEXSHADE_MVE=0` (the
/// switch the before/after measurements of `docs/mve.md` were made with).
fn expansion_enabled() -> bool {
    std::env::var_os("TEXSHADE_MVE").is_none_or(|v| v != "0")
}

/// Try II = bound, bound + step, ... below the list schedule's length, then the list
/// schedule itself. With `keep`, each placement is copied there before it is allocated,
/// so it holds the one the schedule was built from.
fn search(
    stage: &ScalarStage,
    machine: &Machine,
    keep: Option<&mut Option<Placement>>,
    expansion: bool,
) -> Result<Schedule, SchedError> {
    let refused = RefCell::new(None);
    let mut s = search_ii(stage, machine, keep, (expansion, &refused))?;
    // Say why expansion did not serve a lower II (II was raised instead).
    if let Some((at, why)) = refused.take().filter(|(at, _)| *at < s.ii) {
        if s.expansion.is_none() {
            s.expansion_refused = Some(format!("at II {at}: {why}"));
        }
    }
    Ok(s)
}

fn search_ii(
    stage: &ScalarStage,
    machine: &Machine,
    mut keep: Option<&mut Option<Placement>>,
    (expansion, refused_expansion): (bool, &RefCell<Option<(u32, String)>>),
) -> Result<Schedule, SchedError> {
    check_stage(stage, machine)?;
    let bounds = bounds::compute(stage, machine);
    let preloads = modulo::preload_values(stage);
    if preloads.len() as u64 > u64::from(machine.registers()) {
        return Err(SchedError::DoesNotFit {
            reason: format!(
                "{} constants and params need a register each, the machine has {} registers",
                preloads.len(),
                machine.registers()
            ),
        });
    }
    // II steps by 1: no bus cycle is owned (SPEC section 3).
    let step = 1;
    let mut search = Search {
        stage,
        machine,
        bounds,
        base: Plan::default(),
        memo: modulo::PreloadMemo::default(),
        retries: Cell::new(MAX_RETRIES),
        variant: Cell::new(0),
        variants_left: Cell::new(
            (VARIED_OPS / stage.nodes.len().max(1)).min(3 * VARIANTS as usize) as u32,
        ),
        delaying: Cell::new(false),
        pinning: Cell::new(false),
        leading: Cell::new(false),
        expansion,
        expansion_refused: refused_expansion,
    };
    let mut base = Plan::default();
    let list = search
        .place(None, &mut base)
        .map_err(|f| SchedError::DoesNotFit { reason: f.reason })?;
    search.base = base;
    let cap = list_ii(&list.timing, machine).max(search.bounds.ii);
    let mut raised_by = None;
    let mut ii = search.bounds.ii;
    // First the IIs one step apart, as far as a schedule is usually found; past them the
    // step doubles per refusal, and a schedule found that way is brought down by
    // bisection to the least II that gives one between it and the last refusal. On a long
    // stage (thousands of ops, II in the thousands) the gap between the bound and the
    // first II that allocates spans hundreds of steps, each a whole placement; this takes
    // their logarithm. Every stage of the corpus finds its II within the first steps, so
    // its schedules are those of the plain walk.
    let mut stride = step;
    let mut tried = 0;
    let mut refused = None;
    while ii < cap {
        match search.varied(ii, &mut keep, raised_by) {
            Ok(s) => {
                return Ok(match refused {
                    Some(lo) => search.lower(lo, (ii, s), step, &mut keep, raised_by),
                    None => s,
                })
            }
            Err(r) => raised_by = raised_by.or(Some(r.resource())),
        }
        tried += 1;
        if tried >= STEPS_BEFORE_DOUBLING {
            refused = Some(ii);
            stride *= 2;
        }
        ii += stride;
    }
    if cap > search.bounds.ii && raised_by.is_none() {
        raised_by = Some(Resource::Slots);
    }
    match search.sequence(cap, Some(list), &mut keep, raised_by) {
        // Between the last refusal and the cap, a lower II may still schedule.
        Ok(s) => Ok(match refused {
            Some(lo) => search.lower(lo, (cap, s), step, &mut keep, raised_by),
            None => s,
        }),
        Err(Refused::Allocate(e)) => Err(SchedError::DoesNotFit {
            reason: e.to_string(),
        }),
        Err(Refused::Place(f)) => Err(SchedError::DoesNotFit { reason: f.reason }),
    }
}

/// The least II at which the list schedule `t` (one fragment alone) is a valid modulo
/// schedule: its length, so that no fragment overlaps the next, and past every bus
/// transfer's last row (a transfer at `c` occupies the bus through `c + PEs - 1`), so
/// that no transfer meets the next fragment's around the circle.
fn list_ii(t: &Timing, machine: &Machine) -> u32 {
    let pes = machine.processing_elements;
    let transfers = t.arrival.iter().chain(&t.output).map(|c| c + pes);
    transfers.fold(t.length, u32::max).max(1)
}

/// IIs tried one step apart before the step starts doubling (see [`search`]).
const STEPS_BEFORE_DOUBLING: u32 = 4;

impl Search<'_> {
    /// The least II that gives a schedule in `lo + step ..= hi` by bisection (in steps),
    /// given that `lo` was refused and `hi` gave `found`: as if success were monotone in
    /// II, which it nearly is; where it is not, the II found is still one that schedules.
    /// With `keep`, it holds the placement of the schedule returned.
    fn lower(
        &self,
        mut lo: u32,
        (mut hi, mut found): (u32, Schedule),
        step: u32,
        keep: &mut Option<&mut Option<Placement>>,
        raised_by: Option<Resource>,
    ) -> Schedule {
        let mut kept = keep.as_mut().and_then(|k| k.take());
        while hi - lo > step {
            let mid = lo + ((hi - lo) / step / 2).max(1) * step;
            match self.sequence(mid, None, keep, raised_by) {
                Ok(s) => {
                    (hi, found) = (mid, s);
                    kept = keep.as_mut().and_then(|k| k.take());
                }
                Err(_) => lo = mid,
            }
        }
        if let Some(k) = keep {
            **k = kept;
        }
        found
    }
}

/// Placement variants ([`modulo::Options::variant`]) tried at one II besides the plain
/// placement, at most.
const VARIANTS: u32 = 12;
/// IIs above the bound at which variants are tried before II is raised further.
const VARIED_IIS: u32 = 2;
/// Variants for one whole search, at most `VARIED_OPS / ops` (and 3 x [`VARIANTS`]):
/// a long stage (thousands of ops) gets fewer variants, or none, so that the search's
/// growth with the stage's length stays that of the plain placement (`docs/perf.md`,
/// issue 14 item 10).
const VARIED_OPS: usize = 2048;

impl Search<'_> {
    /// [`Search::sequence`] at `ii`, backing up where the plain placement falls short:
    /// when it fails, or its length is above the bound, the stage is placed again with
    /// up to [`VARIANTS`] perturbed priorities and bank ties (half as many for a
    /// failing II; fewer for a long stage, [`VARIED_OPS`]), and the best schedule kept
    /// (allocated first, then the shortest; the plain one on a tie). Variants for a
    /// failing II are tried only within [`VARIED_IIS`] of the bound, where a schedule is
    /// likely to exist, so that a stage whose II must rise far does not pay them at
    /// every step. Each variant starts with the retries the plain placement had.
    ///
    /// Then, while no schedule meets the length bound (and the stage has at most
    /// [`BACKED_OPS`] ops), the ways of backing up that aim at what went wrong: producers
    /// delayed where a value outlived II ([`Search::delaying`], [`DELAYED_VARIANTS`]
    /// placements), and the items that slipped on the critical path pinned where they
    /// were ready ([`Search::pinning`], [`PINNED_VARIANTS`]); where the bus held the best
    /// length, the input the critical path starts from first on the bus, then pins
    /// ([`Search::leading`], [`LEAD_VARIANTS`]). They come after the
    /// variants and a schedule replaces the best only when it is better, so no schedule
    /// gets worse for them.
    fn varied(
        &self,
        ii: u32,
        keep: &mut Option<&mut Option<Placement>>,
        raised_by: Option<Resource>,
    ) -> Result<Schedule, Refused> {
        let retries = self.retries.get();
        let first = self.sequence(ii, None, keep, raised_by);
        let short = |s: &Schedule| s.length <= self.bounds.length;
        match &first {
            Ok(s) if short(s) => return first,
            Err(_) if ii > self.bounds.ii + VARIED_IIS => return first,
            _ => {}
        }
        let per_ii = if first.is_ok() {
            VARIANTS
        } else {
            VARIANTS / 2
        };
        let variants = per_ii.min(self.variants_left.get());
        // (variant, delaying, pinning, leading) of each placement tried after the plain
        // one.
        let mut tries: Vec<(u32, bool, bool, bool)> =
            (1..=variants).map(|v| (v, false, false, false)).collect();
        if self.stage.nodes.len() <= BACKED_OPS {
            tries.extend((0..DELAYED_VARIANTS).map(|v| (v, true, false, false)));
            tries.extend(PINNED_VARIANTS.iter().map(|&(v, d)| (v, d, true, false)));
            tries.extend(LEAD_VARIANTS.iter().map(|&(v, p)| (v, false, p, true)));
        }
        let mut best = first;
        let mut kept = keep.as_mut().and_then(|k| k.take());
        let left = self.retries.get();
        for (v, delaying, pinning, leading) in tries {
            // Leading only where the bus order held the best schedule's length.
            let bus_held = |s: &Schedule| s.length_held_by == Some(Resource::InputBus);
            if leading && !best.as_ref().is_ok_and(bus_held) {
                continue;
            }
            if !delaying && !pinning && !leading {
                self.variants_left.set(self.variants_left.get() - 1);
            }
            self.variant.set(v);
            self.delaying.set(delaying);
            self.pinning.set(pinning);
            self.leading.set(leading);
            self.retries.set(retries);
            let r = self.sequence(ii, None, keep, raised_by);
            let better = match (&r, &best) {
                (Ok(s), Ok(b)) => s.length < b.length,
                (Ok(_), Err(_)) => true,
                _ => false,
            };
            if better {
                best = r;
                kept = keep.as_mut().and_then(|k| k.take());
                if best.as_ref().is_ok_and(short) {
                    break;
                }
            }
        }
        self.variant.set(0);
        self.delaying.set(false);
        self.pinning.set(false);
        self.leading.set(false);
        self.retries.set(left);
        if let Some(k) = keep {
            **k = kept;
        }
        best
    }
}

/// Stages with more ops than this get no delayed or pinned placements ([`Search::varied`]):
/// each is a placement or more, and a long stage (hundreds of ops and up) would pay them
/// at every II near its bound (`docs/perf.md`, growth with the shader's length). Every
/// stage of the corpus has fewer (stress-chain, the largest, 160).
const BACKED_OPS: usize = 256;

/// Placements with delayed producers ([`Search::delaying`]) tried at one II, at most.
const DELAYED_VARIANTS: u32 = 4;
/// The placements with pins ([`Search::pinning`]) tried at one II: (variant, delaying).
const PINNED_VARIANTS: [(u32, bool); 6] = [
    (0, false),
    (0, true),
    (1, false),
    (2, false),
    (3, false),
    (4, false),
];
/// The placements with a leading input ([`Search::leading`]) tried at one II: (variant,
/// pinning).
const LEAD_VARIANTS: [(u32, bool); 2] = [(0, true), (1, true)];
/// Rounds of leading ([`Search::leading`]) per placement attempt, at most.
const LEAD_ROUNDS: usize = 1;
/// Producers delayed per placement attempt, at most.
const MAX_DELAYS: u32 = 12;

/// Bank clashes fixed per placement attempt, at most.
const MAX_CLASH_FIXES: u32 = 16;
/// Inputs moved to the end of the bus order, and nodes moved to the front of the
/// placement, per II, at most.
const MAX_REORDERS: usize = 4;
/// Placements for backing up per search, at most (see [`Search::retries`]).
const MAX_RETRIES: u32 = 12;
/// Rounds of lifetime splitting per II, at most.
const MAX_SPLIT_ROUNDS: u32 = 8;

/// Place the stage at `ii` (`None`: list schedule), adding copies and duplicated
/// preloads to `plan` where a bank clash or a lifetime longer than II calls for them.
/// `memo` carries the preloads' banks from one placement of a stage to the next.
fn attempt(
    search: &Search,
    ii: Option<u32>,
    plan: &mut Plan,
    // With modulo variable expansion (`Options::expanding`).
    long_lifetimes: bool,
) -> Result<(Augmented, Timing), modulo::Failure> {
    let (stage, machine, bounds, memo) =
        (search.stage, search.machine, &search.bounds, &search.memo);
    // Take one placement from the search's budget for backing up.
    let retry = || {
        let left = search.retries.get();
        search.retries.set(left.saturating_sub(1));
        left > 0
    };
    let (mut clash_fixes, mut splits) = (0, 0);
    let mut stagger = false;
    // Per node of the augmented stage: the least issue cycle asked by a delay (see
    // `Search::delaying`); empty until a delay is asked, cleared when the plan changes.
    let mut delays: Vec<u32> = Vec::new();
    let mut delayed = 0;
    let mut not_before: Vec<u32> = Vec::new();
    let (mut late, mut early): (Vec<u16>, Vec<u32>) = (Vec::new(), Vec::new());
    // Inputs placed first (see `modulo::Options::early_inputs`), when delaying or pinning.
    let mut first: Vec<u16> = Vec::new();
    // Pinning (`Search::pinning`): the items pinned, those tried, and the shortest
    // placement so far with its stage.
    let (mut pins, mut tried): (Vec<modulo::Pin>, Vec<modulo::Pin>) = (Vec::new(), Vec::new());
    let mut shortest: Option<(Augmented, Timing)> = None;
    let (mut rounds, mut last_pins) = (0, 0);
    // Leading (`Search::leading`): inputs put first on the bus.
    let (mut led, mut just_led) = (0, false);
    loop {
        let aug = plan.materialise(stage);
        let b = if plan.is_empty() {
            bounds.clone()
        } else {
            let (node_height, input_height) = bounds::heights(&aug.stage, machine);
            Bounds {
                node_height,
                input_height,
                ..bounds.clone()
            }
        };
        if !delays.is_empty() {
            not_before.clear();
            not_before.extend((0..aug.stage.nodes.len()).map(|i| {
                let asked = aug.not_before.get(i).copied().unwrap_or(0);
                asked.max(delays.get(i).copied().unwrap_or(0))
            }));
        }
        let opts = modulo::Options {
            not_before: if delays.is_empty() {
                &aug.not_before
            } else {
                &not_before
            },
            long_lifetimes,
            expanding: long_lifetimes,
            preloads: Some(memo),
            stagger,
            late_inputs: &late,
            early_nodes: &early,
            early_inputs: &first,
            variant: search.variant.get(),
            pins: &pins,
        };
        let failure = match modulo::place(&aug.stage, machine, ii, &b, opts) {
            Ok(t) => {
                // Pin an item that slipped on this placement's critical path and place
                // again, keeping the shortest.
                let pinning = search.pinning.get() && ii.is_some() && rounds < PIN_ROUNDS;
                let pin = if pinning && t.length > b.length {
                    slipped(&aug.stage, &t, &tried)
                } else {
                    None
                };
                // Or put first on the bus the input the critical path starts from.
                let leading = search.leading.get()
                    && led < LEAD_ROUNDS
                    && ii.is_some()
                    && t.length > b.length;
                let lead = leading
                    .then(|| critical_waits(&aug.stage, &t).1)
                    .flatten()
                    .filter(|&i| first.first() != Some(&i));
                // Just led, the new order's placement is the one to pin from on a tie.
                let led_now = std::mem::take(&mut just_led);
                if shortest
                    .as_ref()
                    .is_none_or(|(_, s)| t.length < s.length || (led_now && t.length == s.length))
                {
                    last_pins = pins.len();
                    shortest = Some((aug, t));
                }
                if let Some(lead) = lead {
                    first.clear();
                    first.push(lead);
                    let h = b.input_height[usize::from(lead)];
                    first.extend(
                        (0..b.input_height.len() as u16)
                            .filter(|&i| i != lead && b.input_height[usize::from(i)] >= h),
                    );
                    led += 1;
                    just_led = true;
                    pins.clear();
                    tried.clear();
                    last_pins = 0;
                    continue;
                }
                if let Some(pin) = pin {
                    tried.push(pin);
                    pins.push(pin);
                    rounds += 1;
                    continue;
                }
                return Ok(shortest.take().expect("just set"));
            }
            Err(f) => f,
        };
        // A bus that refused may fit its transfers spread (`Options::stagger`).
        let bus = matches!(failure.resource, Resource::InputBus | Resource::OutputBus);
        if bus && ii.is_some() && !stagger && retry() {
            stagger = true;
            continue;
        }
        // Delaying: the producer of a value that would outlive II issues later.
        if let (Some(_), Some((j, at)), true) = (ii, failure.late_node, search.delaying.get()) {
            let j = j as usize;
            if delayed < MAX_DELAYS && j < aug.stage.nodes.len() {
                if delays.is_empty() {
                    delays = vec![0; aug.stage.nodes.len()];
                }
                if delays[j] < at {
                    delays[j] = at;
                    delayed += 1;
                    continue;
                }
            }
        }
        // Delaying or pinning: an input whose components found no banks to land in goes
        // on the bus first.
        let reordering = search.delaying.get() || search.pinning.get();
        if let (Some(_), Some(Operand::Input { input, .. }), true) = (ii, failure.clash, reordering)
        {
            let ports = matches!(failure.resource, Resource::WritePorts | Resource::InputBus);
            if ports && first.len() < MAX_REORDERS && !first.contains(&input) {
                first.push(input);
                continue;
            }
        }
        // Before copies or a higher II: an input that lives too long may arrive later,
        // and a node that found the table full may find room placed earlier.
        if ii.is_some() {
            if let Some(Operand::Input { input, .. }) = failure.too_long {
                if late.len() < MAX_REORDERS && !late.contains(&input) && retry() {
                    late.push(input);
                    continue;
                }
            }
            if let Some(n) = failure.no_cycle {
                if early.len() < MAX_REORDERS && !early.contains(&n) && retry() {
                    early.push(n);
                    continue;
                }
            }
        }
        if let Some(v) = failure.clash {
            if clash_fixes < MAX_CLASH_FIXES && plan.fix_clash(stage, &aug, v) {
                clash_fixes += 1;
                delays.clear();
                pins.clear();
                continue;
            }
            return give_up(failure, &mut shortest);
        }
        if let (Some(ii), Resource::Registers) = (ii, failure.resource) {
            if splits < MAX_SPLIT_ROUNDS {
                let trial = modulo::Options {
                    long_lifetimes: true,
                    ..opts
                };
                match modulo::place(&aug.stage, machine, Some(ii), &b, trial) {
                    Ok(t) => {
                        let lat = machine.latency(ScalarOp::Mov);
                        if plan.split_lifetimes(stage, &aug, &t, ii, lat) {
                            splits += 1;
                            delays.clear();
                            pins.clear();
                            continue;
                        }
                    }
                    Err(modulo::Failure { clash: Some(v), .. })
                        if clash_fixes < MAX_CLASH_FIXES && plan.fix_clash(stage, &aug, v) =>
                    {
                        clash_fixes += 1;
                        delays.clear();
                        pins.clear();
                        continue;
                    }
                    Err(modulo::Failure {
                        no_cycle: Some(n), ..
                    }) if early.len() < MAX_REORDERS && !early.contains(&n) && retry() => {
                        early.push(n);
                        continue;
                    }
                    Err(_) => {}
                }
            }
        }
        // A pin that led nowhere: drop it and pin another item of the shortest.
        if !pins.is_empty() && rounds < PIN_ROUNDS {
            // Back to the pins of the shortest placement, plus another of its slips.
            pins.truncate(last_pins);
            if let Some((aug, t)) = shortest.as_ref() {
                if let Some(pin) = slipped(&aug.stage, t, &tried) {
                    tried.push(pin);
                    pins.push(pin);
                    rounds += 1;
                    continue;
                }
            }
        }
        return give_up(failure, &mut shortest);
    }
}

/// The end of [`attempt`] when `failure` cannot be backed out of: the shortest
/// placement found before it (with pins), if any.
fn give_up(
    failure: modulo::Failure,
    shortest: &mut Option<(Augmented, Timing)>,
) -> Result<(Augmented, Timing), modulo::Failure> {
    shortest.take().ok_or(failure)
}

/// Rounds of pinning ([`Search::pinning`]) per placement attempt, at most.
const PIN_ROUNDS: usize = 10;

/// The item on `t`'s critical path ([`critical_waits`]) that waited longest past the
/// cycle its operands were ready, as a pin at that cycle; none of `tried`.
fn slipped(stage: &ScalarStage, t: &Timing, tried: &[modulo::Pin]) -> Option<modulo::Pin> {
    let mut best: Option<(u32, modulo::Pin)> = None;
    for (wait, pin) in critical_waits(stage, t).0 {
        if wait > 0 && !tried.contains(&pin) && best.is_none_or(|(w, _)| wait > w) {
            best = Some((wait, pin));
        }
    }
    best.map(|(_, p)| p)
}

/// The items on `t`'s critical path, walked back from the last output through the
/// operand that landed last (the first in operand order on a tie): each as a pin at the
/// cycle its operands were ready, with the cycles it waited past it, in the order of
/// the walk; and the input the walk ends at, if it ends at one.
fn critical_waits(stage: &ScalarStage, t: &Timing) -> (Vec<(u32, modulo::Pin)>, Option<u16>) {
    let land = |o: Operand| t.land_of(o).unwrap_or(0);
    let ready = |ops: &mut dyn Iterator<Item = Operand>| -> (u32, Option<Operand>) {
        ops.fold((0, None), |(c, w), o| {
            if super::is_preload(o) || land(o) < c || (land(o) == c && w.is_some()) {
                (c, w)
            } else {
                (land(o), Some(o))
            }
        })
    };
    let Some(last) = (0..stage.results.len()).max_by_key(|&r| t.output[r]) else {
        return (Vec::new(), None);
    };
    let (r_ready, mut next) = ready(&mut stage.results[last].iter().flatten().copied());
    let mut waits = vec![(
        t.output[last].saturating_sub(r_ready),
        modulo::Pin::Output {
            result: last as u32,
            cycle: r_ready,
        },
    )];
    while let Some(Operand::Node(j)) = next {
        if waits.len() > stage.nodes.len() {
            break;
        }
        let n = &stage.nodes[j as usize];
        let (rdy, w) = ready(&mut n.args[..n.op.arity()].iter().copied());
        waits.push((
            t.issue[j as usize].saturating_sub(rdy),
            modulo::Pin::Node {
                node: j,
                cycle: rdy,
            },
        ));
        next = w;
    }
    let input = match next {
        Some(Operand::Input { input, .. }) => Some(input),
        _ => None,
    };
    (waits, input)
}

#[allow(clippy::too_many_arguments)]
fn build(
    stage: &ScalarStage,
    aug: &Augmented,
    machine: &Machine,
    bounds: &Bounds,
    timing: &Timing,
    (regs, registers_held_by): &(Allocation<Value>, Option<Resource>),
    ii: u32,
    ii_raised_by: Option<Resource>,
) -> Schedule {
    let values = &timing.values;
    let reg = |o: Operand| {
        regs.reg[values.of(o)].expect("the allocator gave every value read a register")
    };
    let mut by_cycle: BTreeMap<u32, Vec<ScheduledOp>> = BTreeMap::new();
    for (i, n) in aug.stage.nodes.iter().enumerate() {
        let cycle = timing.issue[i];
        let ops = by_cycle.entry(cycle).or_default();
        ops.push(ScheduledOp {
            slot: 0,
            origin: aug.origin[i].map_or(Origin::Copy, Origin::Node),
            op: n.op,
            shift: n.shift.map(|s| s.get()),
            dst: reg(Operand::Node(i as u32)),
            srcs: n.args[..n.op.arity()].iter().map(|&a| reg(a)).collect(),
        });
    }
    let bundles: Vec<Bundle> = by_cycle
        .into_iter()
        .map(|(cycle, mut ops)| {
            for (s, op) in ops.iter_mut().enumerate() {
                op.slot = s as u32;
            }
            Bundle { cycle, ops }
        })
        .collect();
    let arrivals = timing
        .arrival
        .iter()
        .enumerate()
        .map(|(i, &cycle)| Arrival {
            cycle,
            input: i as u16,
            components: (0..4u8)
                .filter_map(|comp| {
                    let o = Operand::Input {
                        input: i as u16,
                        comp,
                    };
                    regs.reg[values.of(o)].map(|r| (comp, r))
                })
                .collect(),
        })
        .collect();
    let outputs = aug
        .stage
        .results
        .iter()
        .enumerate()
        .map(|(r, res)| OutputTransfer {
            cycle: timing.output[r],
            result: r as u32,
            components: res.map(|c| c.map(reg)),
        })
        .collect();
    let preloads = modulo::preload_values(&aug.stage)
        .into_iter()
        .map(|o| Preload {
            reg: reg(o),
            value: match aug.original_preload(o) {
                Operand::Const(index) => PreloadValue::Const {
                    index,
                    value: stage.consts[index as usize],
                },
                Operand::Param { param, comp } => PreloadValue::Param {
                    param: param.0,
                    comp,
                },
                _ => unreachable!("preload_values yields only consts and params"),
            },
        })
        .collect();
    let slots = f64::from(ii) * f64::from(machine.issue_slots);
    Schedule {
        stage: stage.name.clone(),
        machine: machine.clone(),
        ii,
        ii_lower_bound: bounds.ii,
        ii_binding: bounds.binding,
        ii_raised_by: if ii > bounds.ii { ii_raised_by } else { None },
        ii_bounds: bounds.parts.clone(),
        length: timing.length,
        length_lower_bound: bounds.length,
        length_held_by: timing.length_held_by,
        registers: regs.max_live,
        registers_used: regs.used,
        registers_held_by: *registers_held_by,
        passes: 1,
        slot_utilisation: aug.stage.nodes.len() as f64 / slots,
        fragments_per_cycle: f64::from(machine.processing_elements) / f64::from(ii),
        bundles,
        arrivals,
        outputs,
        preloads,
        expansion: None,
        expansion_refused: None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::front;
    use crate::scalarise::lower;

    fn narrow() -> Machine {
        Machine::from_toml(
            "name = \"narrow\"\nissue_slots = 2\nregister_banks = 6\nregisters_per_bank = 12\n\
             processing_elements = 2\n[latency]\nmultiply = 3\nmultiply_add = 4",
        )
        .unwrap()
    }

    /// The stages of corpus shader `name` (`tests/shaders` at the repository root).
    fn corpus_stages(name: &str, m: &Machine) -> Vec<ScalarStage> {
        let path = format!("{}/../tests/shaders/{name}.tsh", env!("CARGO_MANIFEST_DIR"));
        let src = std::fs::read_to_string(path).unwrap();
        let (program, _) = front::parse(&src, &m.limits()).unwrap();
        lower(&program).unwrap().0.stages
    }

    /// Where the variants had left a gap to the exact mode's schedule, the aimed ways of
    /// backing up close it (II / length before them: narrow glossy3 17 / 34 with the
    /// kernel unrolled, narrow eq7 13 / 19, 4 banks stress-inputs 96 / 97, narrow brdf5
    /// 22 / 39): a producer placed later for a value that outlived II, an input that
    /// found no banks placed first, a slipped item pinned where it was ready, the input
    /// the critical path starts from first on the bus. (`tests/quality.rs` verifies
    /// these schedules with the rest of the corpus; the verifier sits above this module.)
    #[test]
    fn backing_up_reaches_the_exact_optima() {
        let banks4 = Machine::from_toml("register_banks = 4\nregisters_per_bank = 16").unwrap();
        for (name, m, ii, length) in [
            ("glossy3", narrow(), 17, 21),
            ("eq7", narrow(), 12, 22),
            ("stress-inputs", banks4, 96, 96),
            ("brdf5", narrow(), 22, 37),
        ] {
            let st = &corpus_stages(name, &m)[0];
            let s = schedule(st, &m).unwrap();
            assert!(
                s.ii < ii || (s.ii == ii && s.length <= length),
                "{name}: {} / {}, want {ii} / {length}",
                s.ii,
                s.length
            );
        }
    }

    /// The critical path of a placement ends at the input that arrived last among those
    /// it reads, and every wait it names is the item's start less its operands' landing:
    /// the input a leading placement puts first on the bus.
    #[test]
    fn the_critical_path_names_the_input_it_starts_from() {
        let m = narrow();
        let st = &corpus_stages("brdf2", &m)[0];
        let b = bounds::compute(st, &m);
        let t = modulo::place(st, &m, Some(b.ii), &b, modulo::Options::PLAIN).unwrap();
        let (waits, input) = critical_waits(st, &t);
        let input = input.expect("brdf2's critical path starts at an input");
        // The walk's first item is the last output; the node reading the input is last.
        assert!(matches!(waits[0].1, modulo::Pin::Output { .. }));
        let Some(&(_, modulo::Pin::Node { node, cycle })) = waits.last() else {
            panic!("the path has a node: {waits:?}");
        };
        let n = &st.nodes[node as usize];
        let args = &n.args[..n.op.arity()];
        assert!(args
            .iter()
            .any(|&a| matches!(a, Operand::Input { input: i, .. } if i == input)));
        // That input is the operand that landed last (the node's ready cycle).
        assert_eq!(t.arrival[usize::from(input)] + 1, cycle);
        for &(wait, pin) in &waits {
            match pin {
                modulo::Pin::Node { node, cycle } => {
                    assert_eq!(t.issue[node as usize] - cycle, wait)
                }
                modulo::Pin::Output { result, cycle } => {
                    assert_eq!(t.output[result as usize] - cycle, wait)
                }
            }
        }
    }

    /// The critical path's slips: in a placement of a stage whose output waits, the item
    /// named waited past the cycle its operands were ready, and is not named again once
    /// tried.
    #[test]
    fn slipped_names_an_item_that_waited() {
        let m = narrow();
        let st = &corpus_stages("glossy3", &m)[0];
        let b = bounds::compute(st, &m);
        let opts = modulo::Options {
            long_lifetimes: true,
            ..modulo::Options::PLAIN
        };
        let t = modulo::place(st, &m, Some(b.ii + 1), &b, opts).unwrap();
        let mut tried = Vec::new();
        while let Some(pin) = slipped(st, &t, &tried) {
            let ready =
                |ops: &[Operand]| ops.iter().filter_map(|&o| t.land_of(o)).max().unwrap_or(0);
            match pin {
                modulo::Pin::Node { node, cycle } => {
                    let n = &st.nodes[node as usize];
                    assert_eq!(cycle, ready(&n.args[..n.op.arity()]));
                    assert!(t.issue[node as usize] > cycle);
                }
                modulo::Pin::Output { result, cycle } => {
                    let ops: Vec<Operand> = st.results[result as usize]
                        .iter()
                        .flatten()
                        .copied()
                        .collect();
                    assert_eq!(cycle, ready(&ops));
                    assert!(t.output[result as usize] > cycle);
                }
            }
            assert!(!tried.contains(&pin));
            tried.push(pin);
        }
        assert!(tried.len() <= st.nodes.len() + st.results.len());
    }
}
