//! Automatic splitting into passes (SPEC section 3: "a shader that does not fit ... is
//! split into passes"; issue 7 item 4).
//!
//! A stage the scheduler refuses ([`SchedError::DoesNotFit`]: too many live values, too
//! many constants, or more inputs than the machine's `max_inputs_per_pass`) is rewritten
//! at the level of the **stack program**, with the language's own feedback:
//!
//! * the stage's instructions are cut after instruction `c`; the prefix becomes a new
//!   stage `NAME.passK` whose final stack is the stack at the cut (`d` entries);
//! * `texgen NAME.passK SET d` carries those entries as fresh coordinate sets
//!   `SET..SET+d` (the lowest range no instruction or `texgen` of the program uses, within
//!   [`Limits::coord_sets`]);
//! * the rest keeps the stage's id and name, so every `texgen` of it and the program's
//!   output still refer to it. It starts by pushing `texcoord SET+d-1` ... `texcoord SET`
//!   (rebuilding the stack bottom first), then restores the `base_param`, `base_light` and
//!   `shift` state in force at the cut, then runs instructions `c..`.
//!
//! # Why this is exact
//!
//! Every colour entry of a stack is already clamped to [-1, 1], a coordinate set carries
//! the f32 of an entry unchanged, and `texcoord` clamps again, which is the identity on a
//! clamped value. So on the naive interpreter the split program leaves bit for bit the
//! stacks the original leaves (tests/split.rs checks naive(original) == naive(split) ==
//! vm(split) on random inputs). A cut is only allowed where no depth value is on the
//! stack (depth values are raw and cannot ride a coordinate set) and the stack is not
//! empty.
//!
//! # The rule
//!
//! Greedy, one refused stage at a time, until the whole program compiles: among the
//! allowed cut points of the refused stage (after its reload prefix, if it is itself the
//! rest of an earlier split), take the **latest cut whose prefix stage schedules** on the
//! machine, found by bisection over the cut points (assuming that a longer prefix fits
//! less; each candidate is really scheduled, so the prefix always fits whatever the
//! shape). The rest is retried, and split again if it is refused. Every split moves at
//! least one original instruction into a finished pass, so this ends; at most
//! [`MAX_PASSES`] passes per program. When even the first cut point's prefix does not
//! fit, the original refusal is returned with that fact appended.
//!
//! Each cut carries its stack in coordinate sets no instruction or `texgen` of the
//! program names yet, and a program may name [`Limits::coord_sets`] (32) of them: a
//! shader whose inputs already use 8 runs out after some 15 cuts of one or two entries
//! (the 4,000-instruction `many` shader of `tests/long_shaders`). That is the language's
//! limit, and the refusal says so, naming the sets used. (Reusing a set once the pass
//! reading it has run would lift it: `texgen` rebinds a set for the stages that follow,
//! so it is sound for the interpreter; the splitter does not do it yet.)
//!
//! Costs, stated honestly: an input read on both sides of a cut is delivered in both
//! passes, and each carried entry is one more input of the later pass (II bounds grow
//! accordingly; `texshade compile` prints each pass's schedule against its own bounds).
//! A cut carries the whole stack at that point, so a machine with very few inputs per
//! pass can still refuse a shader another partition (of the DAG) would fit: Figure 2
//! splits into 3 passes at `max_inputs_per_pass = 3` and is refused at 2.
//!
//! # Measured
//!
//! Schedule numbers, deterministic: `cargo test -p texshade-compiler --test quality --
//! --nocapture` and `texshade compile FILE [--machine M]` reproduce them.
//!
//! * `tests/shaders/stress-twice.tsh` (20 samples each used early and late: 80 scalars
//!   live, 64 registers) on the default machine: 2 passes; `twice.pass1` II 80 (bound 80),
//!   length 105 (bound 97), 56 live; `twice` II 36 (bound 36), length 37. 116 cycles per
//!   fragment per PE in all, against the unsplit input-bus bound of 80 that no single
//!   pass can reach on this machine.
//! * `stress-inputs.tsh` (24 samples) with `max_inputs_per_pass = 8`: 4 passes, II 32 +
//!   32 + 32 + 12 = 108 against 96 unsplit (the three carried sums are extra inputs).
//! * On the quality test's 4-bank x 16-register machine, `stress-chain` and `stress-wide`,
//!   refused before, now compile in 4 passes each.
//! * The splitting search (bisection, each candidate lowered and scheduled) on
//!   stress-twice: `texshade compile` takes about 3.5 s in a debug build on the loaded
//!   2-core machine; shaders that fit pay nothing (no split is tried).

use std::collections::HashMap;

use serde::Serialize;
use texshade_vm::check::Limits;
use texshade_vm::{Instr, Item, Program, Shift, Stage, StageId, TexGen, TextureKind};

use crate::machine::Machine;
use crate::scalarise::lower;
use crate::sched::{schedule, SchedError};

/// Passes (stages) a split program may have in all.
pub const MAX_PASSES: usize = 64;

/// One `texgen` the splitter added: entries carried from one pass to the next.
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
pub struct Carried {
    /// The earlier pass (a new stage).
    pub from: String,
    /// The later pass reading them with `texcoord`.
    pub to: String,
    /// First coordinate set; entry i from the top of `from`'s stack is set `set + i`.
    pub set: u32,
    /// Number of 4-vectors carried.
    pub count: u32,
    /// Instructions of the original stage that went into `from`.
    pub instructions: usize,
}

/// A program rewritten into passes that fit, and what was carried between them.
#[derive(Clone, Debug, PartialEq)]
pub struct Split {
    pub program: Program,
    pub carried: Vec<Carried>,
}

/// A place a stage may be cut: after `instrs[..at]`, with this machine state.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct Cut {
    at: usize,
    depth: u32,
    shift: Shift,
    base_light: u32,
    base_param: u32,
}

/// The allowed cuts of a stage, in instruction order (see the module doc).
fn cut_points(program: &Program, stage: &Stage) -> Vec<Cut> {
    // true = a depth value.
    let mut stack: Vec<bool> = Vec::new();
    let mut shift = Shift::ZERO;
    let (mut base_light, mut base_param) = (0u32, 0u32);
    let mut cuts = Vec::new();
    for (i, instr) in stage.instrs.iter().enumerate() {
        match *instr {
            Instr::BaseLight(l) => base_light = l,
            Instr::BaseParam(k) => base_param = k,
            Instr::Shift(s) => shift = s,
            Instr::Texture { tex, .. } => {
                stack.push(program.texture_kind(tex) == TextureKind::Depth);
            }
            Instr::Depth(_) => stack.push(true),
            Instr::TexCoord(_)
            | Instr::Lighting(_)
            | Instr::Color
            | Instr::Param(_)
            | Instr::Constant { .. } => stack.push(false),
            Instr::Dup => match stack.last() {
                Some(&d) => stack.push(d),
                None => break,
            },
            Instr::Pop => {
                if stack.pop().is_none() {
                    break;
                }
            }
            Instr::Swap => {
                let n = stack.len();
                if n < 2 {
                    break;
                }
                stack.swap(n - 1, n - 2);
            }
            Instr::Pick(n) => match stack.len().checked_sub(1 + n as usize) {
                Some(j) => stack.push(stack[j]),
                None => break,
            },
            Instr::Roll(n) => match stack.len().checked_sub(1 + n as usize) {
                Some(j) => {
                    let e = stack.remove(j);
                    stack.push(e);
                }
                None => break,
            },
            Instr::Swizzle(_) => {
                if stack.pop().is_none() {
                    break;
                }
                stack.push(false);
            }
            Instr::Mask(_) => {
                if stack.len() < 2 {
                    break;
                }
                stack.truncate(stack.len() - 2);
                stack.push(false);
            }
            Instr::Op(op) => {
                let Some(at) = stack.len().checked_sub(op.arity()) else {
                    break;
                };
                stack.truncate(at);
                stack.push(false);
            }
        }
        let at = i + 1;
        if at < stage.instrs.len() && !stack.is_empty() && !stack.iter().any(|&d| d) {
            cuts.push(Cut {
                at,
                depth: stack.len() as u32,
                shift,
                base_light,
                base_param,
            });
        }
    }
    cuts
}

/// Coordinate sets any instruction or `texgen` of `program` names (absolute).
fn used_sets(program: &Program) -> Vec<bool> {
    let limit = Limits::default().coord_sets as usize;
    let mut used = vec![false; limit];
    let mut mark = |s: u64| {
        if let Some(u) = used.get_mut(s as usize) {
            *u = true;
        }
    };
    for stage in &program.stages {
        let mut base = 0u64;
        for instr in &stage.instrs {
            match *instr {
                Instr::BaseParam(k) => base = u64::from(k),
                Instr::Texture { set, .. } | Instr::TexCoord(set) | Instr::Depth(set) => {
                    mark(base + u64::from(set))
                }
                _ => {}
            }
        }
    }
    for item in &program.items {
        if let Item::TexGen(tg) = item {
            for i in 0..tg.count {
                mark(u64::from(tg.set) + u64::from(i));
            }
        }
    }
    used
}

/// The lowest run of `count` unused coordinate sets.
fn free_sets(program: &Program, count: u32) -> Option<u32> {
    let used = used_sets(program);
    let count = count as usize;
    (0..=used.len().checked_sub(count)?)
        .find(|&k| used[k..k + count].iter().all(|u| !u))
        .map(|k| k as u32)
}

/// `program` with stage `id` cut at `cut`, carrying through sets `set..`. Returns the
/// program and the length of the rest's reload prefix.
fn split_at(program: &Program, id: StageId, cut: &Cut, set: u32, pass: usize) -> (Program, usize) {
    let mut p = program.clone();
    let old = program.stage(id);
    let first = Stage {
        name: format!("{}.pass{pass}", old.name),
        span: old.span,
        instrs: old.instrs[..cut.at].to_vec(),
        spans: old.spans.get(..cut.at).unwrap_or_default().to_vec(),
    };
    let mut prefix: Vec<Instr> = (0..cut.depth)
        .rev()
        .map(|i| Instr::TexCoord(set + i))
        .collect();
    if cut.base_param != 0 {
        prefix.push(Instr::BaseParam(cut.base_param));
    }
    if cut.base_light != 0 {
        prefix.push(Instr::BaseLight(cut.base_light));
    }
    if cut.shift != Shift::ZERO {
        prefix.push(Instr::Shift(cut.shift));
    }
    let reload = prefix.len();
    let mut spans = vec![old.span; reload];
    spans.extend(old.spans.get(cut.at..).unwrap_or_default());
    prefix.extend_from_slice(&old.instrs[cut.at..]);
    let new_id = StageId(p.stages.len() as u16);
    // The output defaults to the last stage of the list, where the new pass goes.
    p.output = Some(
        program
            .output
            .unwrap_or(StageId(program.stages.len().saturating_sub(1) as u16)),
    );
    p.stages.push(first);
    let rest = &mut p.stages[id.0 as usize];
    rest.instrs = prefix;
    rest.spans = spans;
    let at = p
        .items
        .iter()
        .position(|it| *it == Item::Stage(id))
        .unwrap_or(0);
    p.items.insert(
        at,
        Item::TexGen(TexGen {
            stage: new_id,
            set,
            count: cut.depth,
            span: old.span,
        }),
    );
    p.items.insert(at, Item::Stage(new_id));
    (p, reload)
}

/// Does the first pass of this split schedule on `machine`?
fn first_pass_fits(program: &Program, new_id: StageId, machine: &Machine) -> bool {
    let Ok((scalar, _)) = lower(program) else {
        return false;
    };
    match scalar.stages.iter().find(|s| s.id == Some(new_id)) {
        Some(stage) => schedule(stage, machine).is_ok(),
        // Nothing of the prefix is read later: it costs nothing.
        None => true,
    }
}

/// State of one splitting run: the program so far and the reload prefix of each stage
/// that is the rest of an earlier split (a later cut must come after it).
pub(crate) struct Splitter {
    pub split: Split,
    reload: HashMap<u16, usize>,
}

impl Splitter {
    pub fn new(program: &Program) -> Splitter {
        Splitter {
            split: Split {
                program: program.clone(),
                carried: Vec::new(),
            },
            reload: HashMap::new(),
        }
    }

    /// Split the stage named `stage` once, or say why not.
    pub fn split_stage(&mut self, stage: &str, machine: &Machine) -> Result<(), String> {
        let program = &self.split.program;
        if program.stages.len() >= MAX_PASSES || program.stages.len() >= usize::from(u16::MAX) {
            return Err(format!("splitting stopped at {MAX_PASSES} passes"));
        }
        let Some(idx) = program.stages.iter().position(|s| s.name == stage) else {
            return Err(format!("no stage `{stage}` to split"));
        };
        let id = StageId(idx as u16);
        let min_at = self.reload.get(&id.0).copied().unwrap_or(0);
        let cuts: Vec<Cut> = cut_points(program, program.stage(id))
            .into_iter()
            .filter(|c| c.at > min_at)
            .collect();
        let new_id = StageId(program.stages.len() as u16);
        let pass = self.split.carried.iter().filter(|c| c.to == stage).count() + 1;
        let attempt = |cut: &Cut| -> Option<(Program, usize, u32)> {
            let set = free_sets(program, cut.depth)?;
            let (p, reload) = split_at(program, id, cut, set, pass);
            first_pass_fits(&p, new_id, machine).then_some((p, reload, set))
        };
        let Some(mut best) = cuts.first().and_then(|c| attempt(c).map(|r| (0, r))) else {
            return Err(if cuts.is_empty() {
                "no place to cut it into passes (the stack is empty or holds a depth value \
                 wherever it could be cut)"
                    .to_string()
            } else if free_sets(program, cuts[0].depth).is_none() {
                // A limit of the language, not of the splitter: each cut carries its stack
                // in sets no instruction or `texgen` of the program names yet.
                format!(
                    "no {} coordinate sets are free to carry the stack into another pass: the \
                     program and its {} passes so far name {} of the {} sets a program may \
                     name",
                    cuts[0].depth,
                    program.stages.len(),
                    used_sets(program).iter().filter(|u| **u).count(),
                    Limits::default().coord_sets
                )
            } else {
                "not even the shortest first pass of a split fits".to_string()
            });
        };
        // Bisection for the latest fitting cut: `best.0` fits, `hi` is assumed not to.
        let mut hi = cuts.len();
        while hi - best.0 > 1 {
            let mid = best.0 + (hi - best.0) / 2;
            match attempt(&cuts[mid]) {
                Some(r) => best = (mid, r),
                None => hi = mid,
            }
        }
        let (i, (p, reload, set)) = best;
        let cut = cuts[i];
        self.split.carried.push(Carried {
            from: p.stage(new_id).name.clone(),
            to: stage.to_string(),
            set,
            count: cut.depth,
            instructions: cut.at - min_at,
        });
        self.reload.insert(id.0, reload);
        self.split.program = p;
        Ok(())
    }
}

/// Is this the refusal splitting can help with?
pub(crate) fn splittable(e: &SchedError) -> bool {
    matches!(e, SchedError::DoesNotFit { .. })
}

#[cfg(test)]
mod tests {
    use super::Splitter;
    use crate::front;
    use crate::machine::Machine;
    use texshade_vm::Limits;

    /// A shader that must be split but names every coordinate set already is refused with
    /// that reason (the language's limit on sets), not "the first pass does not fit".
    #[test]
    fn a_split_without_free_coordinate_sets_says_so() {
        let mut text = String::from("shader s\n  texture t0 0\n");
        for k in 1..32 {
            text.push_str(&format!("  texture t{k} {k}\n  add\n"));
        }
        // More constants than the default machine's 64 registers.
        for k in 0..80 {
            text.push_str(&format!(
                "  texture t0 0\n  constant1 0.{:02}\n  mad\n",
                k + 10
            ));
        }
        text.push_str("end\n");
        let (program, _) = front::parse(&text, &Limits::default()).unwrap();
        let msg = Splitter::new(&program)
            .split_stage("s", &Machine::default())
            .unwrap_err();
        assert!(
            msg.contains("coordinate sets are free to carry the stack")
                && msg.contains("32 of the 32 sets"),
            "{msg}"
        );
    }
}
