//! The batched bytecode executor.
//!
//! A loaded program ([`load()`]) is a straight-line list of scalar operations over slots;
//! the executor runs it over a batch of [`BATCH`] fragments at once in
//! structure-of-arrays form: one slot is one lane array, and each op is one tight,
//! branch-free loop over the lanes (the `match` on the op happens once per op per batch,
//! never per lane). The tail of a partial batch runs the same loops on a full batch of
//! lanes, of which only the live ones are fetched and written out.
//!
//! # Performance (what was measured, and what was chosen)
//!
//! * [`load::compact`] reuses a slot once its last reader has run, drops raw moves and
//!   dead values, and orders inputs so each coordinate set is gathered once per stage:
//!   Figure 2 runs on a few slots that stay in L1 whatever the batch width.
//! * [`load::drop_identity_clamps`] turns a `clamp` that cannot change its value (a
//!   product, min, max, select or comparison of values already in [-1, 1]) into a raw
//!   finish; a rasterised batch lends its light, colour and texcoord rows in place
//!   ([`BatchInputs::rows`]), clamped straight into their slots; the vector copies
//!   transpose the output to RGBA in registers. Together -2 to -8 % of a peer scene's
//!   frame instructions (docs/perf.md, "The shading VM's share of a frame").
//! * Scratch holds the fetch buffers: no allocation per batch. Comparisons are decided
//!   per op (one loop per kind), the finish per op (one loop per finish kind).
//! * Every lane loop is written over fixed-size arrays, the destination split off the
//!   scratch (`split_at_mut`), so the loops run without bounds or alias checks. The lane
//!   loop is written once (`lanes`, over the lane vector `Lanes`) and each op's meaning
//!   once (the table of [`crate::isa`]); the three copies behind `Kernels` instantiate
//!   them: portable on `f32` (the scalar semantic functions, auto-vectorised for the
//!   build target), and explicit AVX2 (8 lanes) and AVX-512F (16 lanes) instructions in
//!   `simd` (why each instruction is exact is written there). The batch loop is compiled once per copy, the vector ones under
//!   `#[target_feature]` (never FMA); [`Isa::detect`] picks the widest the CPU has.
//! * The auto-vectorised AVX2 loops had spent about 10 instructions per 8 lanes on
//!   `clamp(a * b)` (the NaN-to-zero clamp became compares and blends); the explicit
//!   kernels spend 6 per 16 lanes (load, mul from memory, ordered-compare into a mask,
//!   `min`, zero-masked `max`, store), and slot arrays are 64-byte aligned so no 16-lane
//!   access splits a cache line. Earlier, the auto-vectorised AVX-512 copy measured
//!   within +-7 % of AVX2 and was not chosen; the explicit one is.
//! * The vector kernels address slots straight from the scratch base (slot `s` at
//!   `s * BATCH` floats): the portable loop's per-op split and range checks compiled to
//!   about 60 instructions, more than the 48 of the work of a 16-lane `clamp(a * b)`
//!   over a batch. The invariants this trusts ([`load::compact`]'s) are checked once per
//!   [`Vm`]; a program without them runs the portable loop.
//!
//!   Measured on this machine (Sapphire Rapids, 2 cores shared by 6 builds: ratios
//!   within one run, not absolute times), main 556c396 before vs after, two interleaved
//!   rounds of `texshade bench examples/scenes/peer-fig2.toml --size 2048x2048 --frames
//!   10 --json`, `texshade bench tests/shaders/fig2.tsh --engines vm --fragments 1048576
//!   --inputs precomputed --json` and `LP_NUM_THREADS=2 ../shared/peers/llvmpipe_fig2.py
//!   --json --frames 10`, and the `perf record` share of the batch loop in a 5-frame
//!   scene run:
//!
//!   | measure | before (AVX2, auto-vectorised) | after (AVX-512 kernels) |
//!   | ---     | ---    | ---   |
//!   | fig2 VM alone, precomputed inputs, Mfragments/s | 63.1, 57.2 | 118.9, 116.8 |
//!   | peer scene 2048x2048, ms/frame | 432, 448 | 314, 314 |
//!   | llvmpipe / texshade (llvmpipe 260, 224 ms) | 0.60, 0.50 | 0.83, 0.71 |
//!   | share of the frame in the batch loop (`perf`) | 31.8 % | 14.2 % |
//!
//!   ([`Isa::detect`] also picks the raster's band loop copy, which now runs AVX-512
//!   too; its time per frame, share times frame time, stayed about the same: 67 vs 65
//!   ms.)
//!
//!   Every shader of the bench, over its procedural inputs (their arithmetic included),
//!   best of 30 interleaved runs of 65536 fragments, Mfragments/s
//!   (`STAGES_PROFILE=NAME:isa:30 target/release/deps/stages-*`; `native` is the bench's
//!   hand-written auto-vectorised shader, the same in both runs, a yardstick for the
//!   machine's load):
//!
//!   | shader | before: AVX2 (chosen) | auto AVX-512 | native | after: AVX2 | AVX-512 (chosen) | native |
//!   | ---    | ---   | ---   | ---   | ---   | ---   | ---   |
//!   | fig2   | 70.4  | 98.1  | 88.5  | 128   | 142   | 104   |
//!   | brdf1  | 110   | 160   | 136   | 137   | 180   | 136   |
//!   | brdf2  |       |       |       | 96.7  | 125   | 53.5  |
//!   | brdf3  |       |       |       | 74.6  | 97.9  | 73.4  |
//!   | brdf4  |       |       |       | 61.3  | 82.8  | 52.9  |
//!   | brdf5  | 31.2  | 50.7  | 53.0  | 81.1  | 90.4  | 63.7  |
//!   | shadow4| 20.5  | 25.4  | 28.9  | 42.2  | 46.6  | 35.5  |
//!   | glossy | 133   | 127   | 109   | 205   | 239   | 142   |
//!
//! * Batch width, swept with `TEXSHADE_BATCH=N cargo build --release` and
//!   `texshade bench FILE --engines vm`, counted with callgrind (instructions per fragment
//!   including the procedural inputs; wall clock on the shared 2-core machine, load ~8,
//!   was too noisy to rank):
//!
//!   | BATCH | fig2 | brdf5 | shadow4 | glossy |
//!   | ---   | ---  | ---   | ---     | ---    |
//!   | 32    | 178  | 311   | 549     | 131    |
//!   | 64    | 147  | 254   | 444     | 88     |
//!   | 128   | 125  | 217   | 385     | 74     |
//!   | 256   | 128  | 221   | 386     | 73     |
//!
//!   (16 was not counted: the loop was inlined differently and the counter missed it;
//!   its wall-clock rate was the lowest of all.) 128 is the knee: per-op dispatch is
//!   amortised, and a slot is 512 bytes, so Figure 2's working set stays near 10 KB.
//!
//! highp: every lane computes with the vm's scalar semantic functions
//! ([`crate::ops::scalar`], [`crate::value::clamp`]) or, in `simd`, with the x86
//! instruction whose definition is that function's, the same f32 operations in the same
//! order as the naive interpreter, so results agree bit for bit. Tests run every copy
//! the CPU has against the portable one (special values, every op and finish) and
//! against the naive interpreter (`tests/vm_prop.rs`, `tests/vm_diff.rs`).

pub(crate) mod lanes;
pub mod load;
pub mod lowp;
mod output;
pub mod per_fragment;
mod semantics;
#[cfg(target_arch = "x86_64")]
mod simd;

use std::ops::Range;

use crate::bytecode::{decode, Bytecode, DecodeError};
use crate::value::clamp;
use load::{CoordSlots, Fetch, LaneOp, Loaded, LoadedInput, ZERO};

pub use load::load;
pub use output::OutputTooShort;
pub use per_fragment::PerFragment;

/// Fragments per batch (see the module docs for how it was chosen). A build can override
/// it with the environment variable `TEXSHADE_BATCH` (a power of two from 16 to 1024), which
/// is how the batch width sweep was run.
pub const BATCH: usize = batch_width(option_env!("TEXSHADE_BATCH"), 128);

// The vector kernels tile a batch with 16-lane vectors.
const _: () = assert!(BATCH.is_multiple_of(16));

const fn batch_width(env: Option<&str>, default: usize) -> usize {
    let Some(s) = env else { return default };
    let b = s.as_bytes();
    let mut i = 0;
    let mut n = 0usize;
    while i < b.len() {
        if !b[i].is_ascii_digit() || n > 1024 {
            return default;
        }
        n = n * 10 + (b[i] - b'0') as usize;
        i += 1;
    }
    if n >= 16 && n <= 1024 && n.is_power_of_two() {
        n
    } else {
        default
    }
}

/// One value per fragment of a batch.
pub type Lane = [f32; BATCH];

/// A batch's worth of 4-vectors, one lane per component.
pub type Lanes4 = [Lane; 4];

/// A batch's coordinates as the samplers read them: one borrowed lane per component. The
/// VM lends an interpolated set's rows in place where the inputs lend them
/// ([`BatchInputs::rows`]) and points into its own buffer where it had to copy (a partial
/// batch, coordinates made by an earlier stage); an owned [`Lanes4`] is viewed with
/// `each_ref()`.
pub type Coords<'a> = [&'a Lane; 4];

/// Where a batch's inputs come from. `frags` is the range of fragment indices (within
/// the whole run) of the batch; lane `i` is fragment `frags.start + i`, and only the first
/// `frags.len()` lanes need be written. Coordinates handed to `sample` are whatever the
/// coordinate set holds for each lane: interpolated, or produced by an earlier stage
/// (a dependent lookup); only their first `frags.len()` lanes are meaningful.
pub trait BatchInputs: Sync {
    fn coord_set(&self, set: u32, frags: Range<usize>, out: &mut Lanes4);
    fn sample(&self, tex: u16, coords: Coords<'_>, frags: Range<usize>, out: &mut Lanes4);
    fn sample_depth(&self, tex: u16, coords: Coords<'_>, frags: Range<usize>, out: &mut Lane);

    /// [`BatchInputs::sample`], given a memo the VM keeps beside `coords`: it is empty
    /// after the VM gathers a coordinate set, and the lookups that follow at the same
    /// coordinates (a shader's lookups of one set are adjacent) see what the first one
    /// left in it. An implementation keeps one function of the coordinates in it (the
    /// projected `(s/q, t/q)`, say, shared by every lookup of the set) and must write
    /// what [`BatchInputs::sample`] would. The default ignores the memo.
    fn sample_memo(
        &self,
        tex: u16,
        coords: Coords<'_>,
        memo: &mut CoordMemo,
        frags: Range<usize>,
        out: &mut Lanes4,
    ) {
        let _ = memo;
        self.sample(tex, coords, frags, out)
    }

    fn light(&self, light: u32, frags: Range<usize>, out: &mut Lanes4);
    fn color(&self, frags: Range<usize>, out: &mut Lanes4);
    fn param(&self, param: u16) -> [f32; 4];

    /// The lanes [`BatchInputs::coord_set`], [`BatchInputs::light`] or
    /// [`BatchInputs::color`] would write for `of`, borrowed where the inputs hold them
    /// as arrays (a rasterised batch's columns), so that the VM clamps them into its
    /// slots in place instead of copying them through its buffer first, and hands a
    /// coordinate set's rows to the samplers as they are ([`Coords`]). A component
    /// `None` reads zeros (an absent column). `None` (the default): call the copying
    /// method; an implementation may answer only for full batches.
    fn rows(&self, of: Rows, frags: Range<usize>) -> Option<[Option<&Lane>; 4]> {
        let _ = (of, frags);
        None
    }

    // The fixed-point family, read by the lowp engine ([`lowp::LowpVm`]). Each must give,
    // lane by lane, a Q2.13 value within half an ulp (2^-14) of the clamped f32 result of
    // the method it shadows, which is what lowp's error bound assumes of an input: the
    // nearest value, as [`lowp::quantize`] rounds it, is always right. The defaults call
    // the f32 method and convert; inputs that hold fixed-point data (an RGBA8 texture) or
    // can compute it directly override them and skip the f32 values.

    /// [`BatchInputs::coord_set`] as Q2.13 values (a texcoord input).
    fn coord_set_q(&self, set: u32, frags: Range<usize>, out: &mut lowp::QLanes4) {
        let mut tmp = [[0.0; BATCH]; 4];
        self.coord_set(set, frags, &mut tmp);
        lowp::quantize_lanes(&tmp, out);
    }
    /// [`BatchInputs::sample`] (a colour texture) as Q2.13 values.
    fn sample_q(&self, tex: u16, coords: Coords<'_>, frags: Range<usize>, out: &mut lowp::QLanes4) {
        let mut tmp = [[0.0; BATCH]; 4];
        self.sample(tex, coords, frags, &mut tmp);
        lowp::quantize_lanes(&tmp, out);
    }
    /// [`BatchInputs::light`] as Q2.13 values.
    fn light_q(&self, light: u32, frags: Range<usize>, out: &mut lowp::QLanes4) {
        let mut tmp = [[0.0; BATCH]; 4];
        self.light(light, frags, &mut tmp);
        lowp::quantize_lanes(&tmp, out);
    }
    /// [`BatchInputs::color`] as Q2.13 values.
    fn color_q(&self, frags: Range<usize>, out: &mut lowp::QLanes4) {
        let mut tmp = [[0.0; BATCH]; 4];
        self.color(frags, &mut tmp);
        lowp::quantize_lanes(&tmp, out);
    }
}

/// Lanes computed from the coordinates the VM holds, kept for the lookups at the same
/// coordinates ([`BatchInputs::sample_memo`]). The VM empties it ([`CoordMemo::clear`])
/// whenever it gathers coordinates; what it holds is the inputs' business: the lanes
/// ([`CoordMemo::get_or_fill`]) and a second set derived from them under a key
/// ([`CoordMemo::derived`]), which goes with them.
#[derive(Clone)]
pub struct CoordMemo {
    lanes: Aligned<Lanes4>,
    full: bool,
    derived: Aligned<Lanes4>,
    /// The key and the word the derived lanes were filled with, if they are.
    derived_key: Option<(u64, u64)>,
}

impl CoordMemo {
    /// An empty memo.
    pub fn new() -> CoordMemo {
        CoordMemo {
            lanes: Aligned([[0.0; BATCH]; 4]),
            full: false,
            derived: Aligned([[0.0; BATCH]; 4]),
            derived_key: None,
        }
    }

    /// Forget what it holds (the coordinates changed).
    pub fn clear(&mut self) {
        self.full = false;
        self.derived_key = None;
    }

    /// What it holds, made by `fill` first when it is empty.
    #[inline]
    pub fn get_or_fill(&mut self, fill: impl FnOnce(&mut Lanes4)) -> &Lanes4 {
        if !self.full {
            fill(&mut self.lanes);
            self.full = true;
            self.derived_key = None;
        }
        &self.lanes
    }

    /// The lanes it holds (filled by `fill` first when empty), the lanes derived from them
    /// under `key` and the word that derivation returned: `derive` makes them from the
    /// held lanes first when they were derived under another key, or not since the held
    /// lanes were made. (The pipeline keeps the texel positions of one texture size
    /// there, for every lookup of a texture of that size at the same coordinates.)
    #[inline]
    pub fn derived(
        &mut self,
        fill: impl FnOnce(&mut Lanes4),
        key: u64,
        derive: impl FnOnce(&Lanes4, &mut Lanes4) -> u64,
    ) -> (&Lanes4, &Lanes4, u64) {
        self.get_or_fill(fill);
        let word = match self.derived_key {
            Some((k, word)) if k == key => word,
            _ => {
                let word = derive(&self.lanes, &mut self.derived);
                self.derived_key = Some((key, word));
                word
            }
        };
        (&self.lanes, &self.derived, word)
    }
}

impl Default for CoordMemo {
    fn default() -> CoordMemo {
        CoordMemo::new()
    }
}

/// An input [`BatchInputs::rows`] may lend in place.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Rows {
    /// Coordinate set `k` ([`BatchInputs::coord_set`]).
    Set(u32),
    /// Light `l` ([`BatchInputs::light`]).
    Light(u32),
    /// The vertex colour ([`BatchInputs::color`]).
    Color,
}

/// The environment variable that forces the copy the whole renderer runs (the VM's batch
/// loop, the raster's band loop and the texture sampler): `portable`, `avx2` or `avx512`
/// ([`Isa::forced`]). Unset or empty: the widest the CPU has. For measuring a narrower
/// copy on a wider CPU (the AVX2 copy on an AVX-512 machine).
pub const ISA_VAR: &str = "TEXSHADE_ISA";

/// Which compiled copy of the batch loop runs: chosen once, when the [`Vm`] is built.
/// Ordered narrowest first.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum Isa {
    /// Whatever the build target allows (SSE2 on x86_64).
    Portable,
    /// x86_64 with AVX2: explicit 8-lane kernels (never FMA).
    Avx2,
    /// x86_64 with AVX-512F: explicit 16-lane kernels (never FMA).
    Avx512,
}

impl Isa {
    /// Every copy, slowest first (tests run each one the CPU has).
    pub const ALL: [Isa; 3] = [Isa::Portable, Isa::Avx2, Isa::Avx512];

    /// The copy to run: the one [`ISA_VAR`] forces ([`Isa::forced`]; an invalid value
    /// is ignored here, the command line refuses it first), else the best this CPU runs:
    /// AVX-512F, else AVX2, else portable.
    pub fn detect() -> Isa {
        match Isa::forced() {
            Ok(Some(isa)) => isa,
            _ => Isa::widest(),
        }
    }

    /// The best copy this CPU runs, whatever [`ISA_VAR`] says.
    pub fn widest() -> Isa {
        Isa::ALL
            .into_iter()
            .rev()
            .find(|isa| isa.available())
            .unwrap_or(Isa::Portable)
    }

    /// Whether this process may run `self`: the CPU runs it and it is not wider than
    /// [`Isa::detect`] (what the other copies of the renderer, such as the sampler's,
    /// check before running a wider kernel).
    pub fn allowed(self) -> bool {
        self.available() && self <= Isa::detect()
    }

    /// The name [`ISA_VAR`] takes for `self`.
    pub fn name(self) -> &'static str {
        match self {
            Isa::Portable => "portable",
            Isa::Avx2 => "avx2",
            Isa::Avx512 => "avx512",
        }
    }

    /// The copy named `name` ([`Isa::name`]), if it is one.
    pub fn from_name(name: &str) -> Option<Isa> {
        Isa::ALL.into_iter().find(|isa| isa.name() == name)
    }

    /// The copy [`ISA_VAR`] forces, read once per process: `Ok(None)` when it is unset
    /// or empty, an error naming the problem when it names no copy or one this CPU lacks.
    pub fn forced() -> Result<Option<Isa>, String> {
        static FORCED: std::sync::OnceLock<Result<Option<Isa>, String>> =
            std::sync::OnceLock::new();
        FORCED
            .get_or_init(|| Isa::parse_forced(std::env::var(ISA_VAR).ok().as_deref()))
            .clone()
    }

    /// [`Isa::forced`] of the value `value` of [`ISA_VAR`].
    pub fn parse_forced(value: Option<&str>) -> Result<Option<Isa>, String> {
        let Some(name) = value.map(str::trim).filter(|v| !v.is_empty()) else {
            return Ok(None);
        };
        let names = Isa::ALL.map(Isa::name).join(", ");
        match Isa::from_name(name) {
            None => Err(format!(
                "{ISA_VAR}={name:?} names no copy of the renderer (one of: {names})"
            )),
            Some(isa) if !isa.available() => Err(format!(
                "{ISA_VAR}={name}: this CPU does not run the {name} copy (it runs up to {})",
                Isa::widest().name()
            )),
            Some(isa) => Ok(Some(isa)),
        }
    }

    /// Whether this CPU runs the copy `self`.
    pub fn available(self) -> bool {
        match self {
            Isa::Portable => true,
            #[cfg(target_arch = "x86_64")]
            Isa::Avx2 => std::arch::is_x86_feature_detected!("avx2"),
            #[cfg(target_arch = "x86_64")]
            Isa::Avx512 => std::arch::is_x86_feature_detected!("avx512f"),
            #[cfg(not(target_arch = "x86_64"))]
            _ => false,
        }
    }
}

/// A loaded program, ready to run on any number of fragments.
#[derive(Clone, Debug)]
pub struct Vm {
    /// As [`load`] resolved it (single assignment, one slot per value).
    loaded: Loaded,
    /// What runs: [`load::compact`] of `loaded`.
    program: Loaded,
    isa: Isa,
    /// Whether `program` keeps the slot invariants the vector kernels take on trust
    /// instead of checking per op ([`slots_in_range`]); without them the portable loop
    /// runs.
    in_range: bool,
}

/// Every op's destination is a real slot (not [`ZERO`]) that none of its sources is,
/// and every slot it names is below `slot_count` ([`load::compact`] guarantees it; it is
/// checked once here so that the vector kernels can index the scratch without checks).
fn slots_in_range(p: &Loaded) -> bool {
    let n = p.slot_count;
    p.stages.iter().flat_map(|s| &s.ops).all(|op| {
        op.dst != ZERO
            && (op.dst as usize) < n
            && op.src.iter().all(|&s| (s as usize) < n && s != op.dst)
    })
}

/// Per-thread working memory: one lane array per slot, and the fetch buffers.
pub struct Scratch {
    slots: Vec<Aligned<Lane>>,
    coords: Box<Aligned<Lanes4>>,
    memo: Box<CoordMemo>,
    tmp: Box<Aligned<Lanes4>>,
}

/// A lane array on a cache-line boundary: a 64-byte vector load or store of it never
/// splits across two lines. (In a plain `Vec<Lane>` the arrays were 16-byte aligned,
/// and most 16-lane accesses touched two lines.)
#[derive(Clone, Copy)]
#[repr(C, align(64))]
pub(crate) struct Aligned<T>(pub(crate) T);

impl<T> std::ops::Deref for Aligned<T> {
    type Target = T;
    fn deref(&self) -> &T {
        &self.0
    }
}

impl<T> std::ops::DerefMut for Aligned<T> {
    fn deref_mut(&mut self) -> &mut T {
        &mut self.0
    }
}

/// The slot arrays of a scratch.
type Slots = [Aligned<Lane>];

impl Vm {
    pub fn new(bc: &Bytecode) -> Vm {
        Vm::from_loaded(load(bc))
    }

    /// Run a loaded program (compacted here) on the best copy of the loop for this CPU.
    pub fn from_loaded(loaded: Loaded) -> Vm {
        Vm::with_isa(loaded, Isa::detect())
    }

    /// As [`Vm::from_loaded`] with a given copy of the batch loop; one the CPU lacks
    /// falls back to [`Isa::detect`].
    pub fn with_isa(loaded: Loaded, isa: Isa) -> Vm {
        let isa = if isa.available() { isa } else { Isa::detect() };
        let program = load::drop_identity_clamps(&load::compact(&loaded));
        Vm {
            in_range: slots_in_range(&program),
            loaded,
            program,
            isa,
        }
    }

    /// Decode, validate and load bytecode.
    pub fn from_bytes(bytes: &[u8]) -> Result<Vm, DecodeError> {
        Ok(Vm::new(&decode(bytes)?))
    }

    /// The program as [`load()`] resolved it.
    pub fn loaded(&self) -> &Loaded {
        &self.loaded
    }

    /// The program the batch loop runs (slots reused by liveness).
    pub fn compacted(&self) -> &Loaded {
        &self.program
    }

    pub fn isa(&self) -> Isa {
        self.isa
    }

    /// Working memory for one thread, with constants and params in place.
    pub fn scratch(&self, inputs: &dyn BatchInputs) -> Scratch {
        let mut slots = vec![Aligned([0.0; BATCH]); self.program.slot_count.max(1)];
        for &(s, v) in &self.program.consts {
            if let Some(l) = slots.get_mut(s as usize) {
                **l = [v; BATCH];
            }
        }
        for &(s, p, c) in &self.program.params {
            if let Some(l) = slots.get_mut(s as usize) {
                **l = [clamp(inputs.param(p)[c as usize & 3]); BATCH];
            }
        }
        Scratch {
            slots,
            coords: Box::new(Aligned([[0.0; BATCH]; 4])),
            memo: Box::new(CoordMemo::new()),
            tmp: Box::new(Aligned([[0.0; BATCH]; 4])),
        }
    }

    /// Shade fragments `frags` into `out` (one RGBA per fragment, clamped to [0, 1]),
    /// on the calling thread, with a fresh scratch (callers that run often keep one and
    /// call [`Vm::run_with`]). Fragment `frags.start + i` goes to `out[i]`; an `out`
    /// shorter than `frags` is refused before anything is shaded.
    pub fn run(
        &self,
        inputs: &dyn BatchInputs,
        frags: Range<usize>,
        out: &mut [[f32; 4]],
    ) -> Result<(), OutputTooShort> {
        // run_with refuses a short output before it shades anything.
        let mut scratch = self.scratch(inputs);
        self.run_with(&mut scratch, inputs, frags, out)
    }

    /// As [`Vm::run`], reusing `scratch` (made by [`Vm::scratch`] for the same inputs;
    /// one made for another program is replaced).
    pub fn run_with(
        &self,
        scratch: &mut Scratch,
        inputs: &dyn BatchInputs,
        frags: Range<usize>,
        out: &mut [[f32; 4]],
    ) -> Result<(), OutputTooShort> {
        output::room_for(&frags, out)?;
        if scratch.slots.len() < self.program.slot_count {
            *scratch = self.scratch(inputs);
        }
        match self.isa {
            _ if !self.in_range => self.run_batches(Scalar, scratch, inputs, frags, out),
            #[cfg(target_arch = "x86_64")]
            Isa::Avx2 => match simd::Avx2::new() {
                // SAFETY: the token proves AVX2 on this CPU.
                Some(k) => unsafe { self.run_avx2(k, scratch, inputs, frags, out) },
                None => self.run_batches(Scalar, scratch, inputs, frags, out),
            },
            #[cfg(target_arch = "x86_64")]
            Isa::Avx512 => match simd::Avx512::new() {
                // SAFETY: the token proves AVX-512F on this CPU.
                Some(k) => unsafe { self.run_avx512(k, scratch, inputs, frags, out) },
                None => self.run_batches(Scalar, scratch, inputs, frags, out),
            },
            _ => self.run_batches(Scalar, scratch, inputs, frags, out),
        }
        Ok(())
    }

    /// The batch loop compiled for AVX2 with the explicit 8-lane kernels inlined (the
    /// rest of the loop, such as the output interleave, vectorised by the compiler). The
    /// "fma" feature stays off, and Rust never contracts `a * b + c` anyway.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn run_avx2(
        &self,
        k: simd::Avx2,
        scratch: &mut Scratch,
        inputs: &dyn BatchInputs,
        frags: Range<usize>,
        out: &mut [[f32; 4]],
    ) {
        self.run_batches(k, scratch, inputs, frags, out)
    }

    /// The batch loop compiled for AVX-512F with the explicit 16-lane kernels. The target
    /// feature implies FMA to LLVM, but Rust emits no contraction flags and the kernels
    /// name their `mul` and `add`, so `a * b + c` stays two roundings.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f")]
    unsafe fn run_avx512(
        &self,
        k: simd::Avx512,
        scratch: &mut Scratch,
        inputs: &dyn BatchInputs,
        frags: Range<usize>,
        out: &mut [[f32; 4]],
    ) {
        self.run_batches(k, scratch, inputs, frags, out)
    }

    #[inline(always)]
    fn run_batches<K: Kernels>(
        &self,
        k: K,
        scratch: &mut Scratch,
        inputs: &dyn BatchInputs,
        frags: Range<usize>,
        out: &mut [[f32; 4]],
    ) {
        let n = frags.len().min(out.len());
        let mut done = 0;
        while done < n {
            let m = (n - done).min(BATCH);
            let start = frags.start + done;
            self.batch(
                k,
                scratch,
                inputs,
                start..start + m,
                &mut out[done..done + m],
            );
            done += m;
        }
    }

    /// Shade `out.len()` fragments starting at fragment 0, batches spread over the rayon
    /// pool. Results do not depend on the number of threads: each batch is independent.
    pub fn run_parallel(&self, inputs: &dyn BatchInputs, out: &mut [[f32; 4]]) {
        par_chunks(
            out,
            || self.scratch(inputs),
            // Each chunk's range is its own length: never short.
            |scratch, frags, chunk| {
                let _ = self.run_with(scratch, inputs, frags, chunk);
            },
        );
    }

    #[inline(always)]
    fn batch<K: Kernels>(
        &self,
        k: K,
        scratch: &mut Scratch,
        inputs: &dyn BatchInputs,
        frags: Range<usize>,
        out: &mut [[f32; 4]],
    ) {
        let Scratch {
            slots,
            coords,
            memo,
            tmp,
        } = scratch;
        let (coords, tmp): (&mut Lanes4, &mut Lanes4) = (coords, tmp);
        for stage in &self.program.stages {
            // The coordinates held (lent by the inputs, or copied into `coords`): inputs
            // at the same coordinates are adjacent (`compact` orders them so), and each
            // set is gathered once per stage.
            let mut held: Option<CoordSlots> = None;
            let mut lent: Option<Coords<'_>> = None;
            for inp in &stage.inputs {
                // An interpolated light, colour or coordinate set as an input: clamped
                // straight from the inputs' arrays where they lend them (`coords` and
                // `held` stay as they are).
                let of = match inp.fetch {
                    Fetch::Lighting(l) => Some(Rows::Light(l)),
                    Fetch::Color => Some(Rows::Color),
                    Fetch::TexCoord(CoordSlots::Set(k)) => Some(Rows::Set(k)),
                    _ => None,
                };
                if let Some(rows) = of.and_then(|of| inputs.rows(of, frags.clone())) {
                    for (s, row) in inp.slots.iter().zip(rows) {
                        if let Some(dst) = s.and_then(|s| slots.get_mut(s as usize)) {
                            match row {
                                Some(src) => k.clamp_into(dst, src),
                                None => **dst = [0.0; BATCH],
                            }
                        }
                    }
                    continue;
                }
                let at = Held {
                    coords: &mut *coords,
                    memo: &mut *memo,
                    set: &mut held,
                    lent: &mut lent,
                };
                if fetch(inp, slots, inputs, frags.clone(), at, tmp) {
                    continue;
                }
                let clamped = !matches!(
                    inp.fetch,
                    Fetch::Depth(_) | Fetch::Texture { depth: true, .. }
                );
                for (c, s) in inp.slots.iter().enumerate() {
                    if let Some(dst) = s.and_then(|s| slots.get_mut(s as usize)) {
                        if clamped {
                            k.clamp_into(dst, &tmp[c]);
                        } else {
                            **dst = tmp[c];
                        }
                    }
                }
            }
            for op in &stage.ops {
                // SAFETY: `run_with` gives the scratch at least `slot_count` slots, and
                // only a program whose ops keep `slots_in_range` reaches the kernels
                // that rely on it (the portable ones check per op).
                unsafe { k.exec(op, slots) };
            }
        }
        let Some(result) = self
            .program
            .stages
            .get(self.program.output)
            .and_then(|s| s.results.first())
        else {
            return;
        };
        let lane = |c: usize| &slots.get(result[c] as usize).unwrap_or(&slots[0]).0;
        k.store_rgba([lane(0), lane(1), lane(2), lane(3)], out, tmp);
    }
}

#[inline(always)]
fn gather(
    slots: &Slots,
    c: CoordSlots,
    inputs: &dyn BatchInputs,
    frags: Range<usize>,
    out: &mut Lanes4,
) {
    match c {
        CoordSlots::Set(k) => inputs.coord_set(k, frags, out),
        CoordSlots::Slots(s) => {
            for i in 0..4 {
                out[i] = slots.get(s[i] as usize).map_or([0.0; BATCH], |l| l.0);
            }
        }
    }
}

/// The lane loops of a batch: the portable ones ([`Scalar`]) or explicit vector ones
/// (`simd`), every one with the meaning of the scalar semantic functions, bit for bit.
trait Kernels: Copy {
    /// Run one op over all lanes.
    ///
    /// # Safety
    ///
    /// Unless `Self` is [`Scalar`]: the op's destination is not [`ZERO`] and none of its
    /// sources, and every slot it names is below `slots.len()`.
    unsafe fn exec(self, op: &LaneOp, slots: &mut Slots);
    /// `dst = clamp(src)`, lane by lane: an input's stored value.
    fn clamp_into(self, dst: &mut Lane, src: &Lane);
    /// `dst = fragment_component(src)`, lane by lane: the output rule.
    fn fragment_into(self, dst: &mut Lane, src: &Lane);
    /// Pixel `i` of `out` (the first `min(out.len(), BATCH)`) is the output rule of lane
    /// `i` of the four components `lanes`. This one: the rule per component into `tmp`,
    /// then interleaved (the vector copies transpose in registers instead).
    #[inline(always)]
    fn store_rgba(self, lanes: [&Lane; 4], out: &mut [[f32; 4]], tmp: &mut Lanes4) {
        for (t, src) in tmp.iter_mut().zip(lanes) {
            self.fragment_into(t, src);
        }
        for (px, i) in out.iter_mut().zip(0..BATCH) {
            *px = [tmp[0][i], tmp[1][i], tmp[2][i], tmp[3][i]];
        }
    }
}

/// The lane loops over the scalar semantic functions, left to the auto-vectoriser.
#[derive(Clone, Copy)]
struct Scalar;

impl Kernels for Scalar {
    #[inline(always)]
    unsafe fn exec(self, op: &LaneOp, slots: &mut Slots) {
        exec(op, slots)
    }
    #[inline(always)]
    fn clamp_into(self, dst: &mut Lane, src: &Lane) {
        // SAFETY: as in `exec`.
        unsafe { lanes::clamp_into::<f32>(dst, src) }
    }
    #[inline(always)]
    fn fragment_into(self, dst: &mut Lane, src: &Lane) {
        // SAFETY: as in `exec`.
        unsafe { lanes::fragment_into::<f32>(dst, src) }
    }
}

/// Zeros: the rows of the components of a lent set that has no column for them.
static ZEROS: Aligned<Lane> = Aligned([0.0; BATCH]);

/// The coordinates a stage's fetches share: the set last gathered (`set`, `None` before
/// the first), its rows (`lent` by the inputs, or else copied into `coords`), and the
/// inputs' memo of them, emptied at each gather.
struct Held<'a, 'i> {
    coords: &'a mut Lanes4,
    memo: &'a mut CoordMemo,
    set: &'a mut Option<CoordSlots>,
    lent: &'a mut Option<Coords<'i>>,
}

impl<'i> Held<'_, 'i> {
    /// Gather `c` unless it is held already: an interpolated set's rows borrowed where
    /// the inputs lend them ([`BatchInputs::rows`], a full batch), copied into `coords`
    /// otherwise (a partial batch; slots, which a later input of the stage may reuse).
    #[inline(always)]
    fn gather(
        &mut self,
        slots: &Slots,
        c: CoordSlots,
        inputs: &'i dyn BatchInputs,
        frags: Range<usize>,
    ) {
        if *self.set != Some(c) {
            *self.lent = match c {
                CoordSlots::Set(k) => inputs
                    .rows(Rows::Set(k), frags.clone())
                    .map(|rows| rows.map(|r| r.unwrap_or(&ZEROS.0))),
                CoordSlots::Slots(_) => None,
            };
            if self.lent.is_none() {
                gather(slots, c, inputs, frags, self.coords);
            }
            self.memo.clear();
            *self.set = Some(c);
        }
    }
}

/// The rows of the held set: those `lent`, or else the copy in `coords`.
#[inline(always)]
fn held_rows<'s>(lent: &Option<Coords<'s>>, coords: &'s Lanes4) -> Coords<'s> {
    match *lent {
        Some(rows) => rows,
        None => coords.each_ref(),
    }
}

/// Fetch one input into `tmp` (raw: colour inputs are clamped on the way into their
/// slots), gathering its coordinates unless `held` says they are there. A depth input
/// whose one component has a slot (every compiled one) is fetched straight into that
/// slot, where it would be stored unclamped from `tmp`: `true` says it was (the copy
/// through `tmp` was 2 % of the peer shadow case's frame, in callgrind).
#[inline(always)]
fn fetch<'i>(
    inp: &LoadedInput,
    slots: &mut Slots,
    inputs: &'i dyn BatchInputs,
    frags: Range<usize>,
    mut held: Held<'_, 'i>,
    tmp: &mut Lanes4,
) -> bool {
    let lone = match inp.slots {
        [Some(s), None, None, None] if (s as usize) < slots.len() => Some(s as usize),
        _ => None,
    };
    match inp.fetch {
        Fetch::Texture {
            tex,
            depth,
            coords: c,
        } => {
            held.gather(slots, c, inputs, frags.clone());
            let at = held_rows(held.lent, held.coords);
            if !depth {
                inputs.sample_memo(tex, at, held.memo, frags, tmp);
                return false;
            }
            // The coordinates never lie in the slots (those are copied into `coords`).
            match lone {
                Some(s) => inputs.sample_depth(tex, at, frags, &mut slots[s]),
                None => inputs.sample_depth(tex, at, frags, &mut tmp[0]),
            }
            lone.is_some()
        }
        Fetch::TexCoord(c) => {
            held.gather(slots, c, inputs, frags.clone());
            for (t, row) in tmp.iter_mut().zip(held_rows(held.lent, held.coords)) {
                *t = *row;
            }
            false
        }
        Fetch::Depth(c) => {
            held.gather(slots, c, inputs, frags.clone());
            let [_, _, z, w] = held_rows(held.lent, held.coords);
            let d = match lone {
                Some(s) => &mut *slots[s],
                None => &mut tmp[0],
            };
            for (i, d) in d.iter_mut().enumerate() {
                *d = z[i] / w[i];
            }
            lone.is_some()
        }
        Fetch::Lighting(l) => {
            inputs.light(l, frags, tmp);
            false
        }
        Fetch::Color => {
            inputs.color(frags, tmp);
            false
        }
    }
}

/// An op's destination and its three sources. The destination is never one of the op's
/// sources ([`load::compact`]), so the scratch splits around it into the destination and
/// the rest, and the lane loops see disjoint arrays (no alias checks, no bounds checks).
/// `None` for a destination of [`ZERO`] or out of range (nothing to do).
#[inline(always)]
fn split_op<'a>(op: &LaneOp, slots: &'a mut Slots) -> Option<(&'a mut Lane, [&'a Lane; 3])> {
    let d = op.dst as usize;
    if d == ZERO as usize || d >= slots.len() {
        return None;
    }
    let (lo, hi) = slots.split_at_mut(d);
    let (dst, above) = hi.split_first_mut()?;
    let (lo, above) = (&*lo, &*above);
    let zero = &lo[0];
    let src = |i: usize| -> &'a Lane {
        let s = op.src[i] as usize;
        if s < d {
            &lo[s]
        } else {
            // s == d cannot come out of `compact`; it would read zeros.
            above.get(s.wrapping_sub(d + 1)).unwrap_or(zero)
        }
    };
    Some((dst, [src(0), src(1), src(2)]))
}

/// Run one op over all lanes, portable: the table's semantic function on `f32`, over the
/// checked split of the scratch.
#[inline(always)]
fn exec(op: &LaneOp, slots: &mut Slots) {
    let Some((dst, src)) = split_op(op, slots) else {
        return;
    };
    // SAFETY: `f32`'s lane ops are plain Rust: every CPU runs them.
    op.op
        .highp::<f32, _>(unsafe { lanes::OpLoop::new(op.finish, dst, src) });
}

/// The same constant inputs for every fragment (what `texshade eval --engine vm` feeds a
/// batch of one): textures sample their one value wherever they are sampled.
impl BatchInputs for crate::interp::ConstantInputs {
    fn coord_set(&self, set: u32, _frags: Range<usize>, out: &mut Lanes4) {
        let v = crate::interp::FragmentInputs::coord_set(self, set);
        broadcast(v, out);
    }
    fn sample(&self, tex: u16, _coords: Coords<'_>, _frags: Range<usize>, out: &mut Lanes4) {
        let v = self.textures.get(tex as usize).copied().unwrap_or([0.0; 4]);
        broadcast(v, out);
    }
    fn sample_depth(&self, tex: u16, _coords: Coords<'_>, _frags: Range<usize>, out: &mut Lane) {
        let v = self.textures.get(tex as usize).copied().unwrap_or([0.0; 4]);
        *out = [v[0]; BATCH];
    }
    fn light(&self, light: u32, _frags: Range<usize>, out: &mut Lanes4) {
        broadcast(crate::interp::FragmentInputs::light(self, light), out);
    }
    fn color(&self, _frags: Range<usize>, out: &mut Lanes4) {
        broadcast(self.color, out);
    }
    fn param(&self, param: u16) -> [f32; 4] {
        self.params.get(param as usize).copied().unwrap_or([0.0; 4])
    }
    // Fixed point: one conversion per component, not per lane.
    fn coord_set_q(&self, set: u32, _frags: Range<usize>, out: &mut lowp::QLanes4) {
        let v = crate::interp::FragmentInputs::coord_set(self, set);
        lowp::broadcast_q(v, out);
    }
    fn sample_q(&self, tex: u16, _c: Coords<'_>, _frags: Range<usize>, out: &mut lowp::QLanes4) {
        let v = self.textures.get(tex as usize).copied().unwrap_or([0.0; 4]);
        lowp::broadcast_q(v, out);
    }
    fn light_q(&self, light: u32, _frags: Range<usize>, out: &mut lowp::QLanes4) {
        lowp::broadcast_q(crate::interp::FragmentInputs::light(self, light), out);
    }
    fn color_q(&self, _frags: Range<usize>, out: &mut lowp::QLanes4) {
        lowp::broadcast_q(self.color, out);
    }
}

/// The threading policy both engines share: `out` split into chunks of 16 batches over
/// the rayon pool, each thread with its own scratch. A chunk's fragments are
/// `start..start + len` whatever thread runs it, so results do not depend on the thread
/// count.
pub(crate) fn par_chunks<S>(
    out: &mut [[f32; 4]],
    scratch: impl Fn() -> S + Sync + Send,
    run: impl Fn(&mut S, Range<usize>, &mut [[f32; 4]]) + Sync + Send,
) {
    use rayon::prelude::*;
    const CHUNK: usize = BATCH * 16;
    out.par_chunks_mut(CHUNK)
        .enumerate()
        .for_each_init(scratch, |scratch, (i, chunk)| {
            let start = i * CHUNK;
            run(scratch, start..start + chunk.len(), chunk);
        });
}

/// Every lane of `out` set to `v`.
pub fn broadcast(v: [f32; 4], out: &mut Lanes4) {
    for (lane, x) in out.iter_mut().zip(v) {
        *lane = [x; BATCH];
    }
}

#[cfg(test)]
mod tests {

    /// The derived lanes live as long as the lanes under one key: made once per key,
    /// again after another key, a refill or a clear, and the word goes with them.
    #[test]
    fn derived_lanes_follow_their_key_and_the_lanes() {
        let mut memo = CoordMemo::new();
        let derivations = std::cell::Cell::new(0);
        let fill = |m: &mut Lanes4| m[0][0] = 2.0;
        let derive = |key: u64| {
            let d = &derivations;
            move |l: &Lanes4, out: &mut Lanes4| {
                d.set(d.get() + 1);
                out[1][3] = l[0][0] * key as f32;
                key + 100
            }
        };
        let (l, d, w) = memo.derived(fill, 3, derive(3));
        assert_eq!((l[0][0], d[1][3], w, derivations.get()), (2.0, 6.0, 103, 1));
        let (_, d, w) = memo.derived(fill, 3, derive(3));
        assert_eq!((d[1][3], w, derivations.get()), (6.0, 103, 1));
        let (_, d, w) = memo.derived(fill, 5, derive(5));
        assert_eq!((d[1][3], w, derivations.get()), (10.0, 105, 2));
        memo.clear();
        let (_, _, w) = memo.derived(|m| m[0][0] = 4.0, 5, derive(5));
        assert_eq!((w, derivations.get()), (105, 3));
        assert_eq!(memo.derived(fill, 5, derive(5)).1[1][3], 20.0);
        assert_eq!(derivations.get(), 3);
        // Lanes filled anew (after a clear, through `get_or_fill`) drop the derived ones.
        memo.clear();
        memo.get_or_fill(|m| m[0][0] = 1.0);
        assert_eq!(memo.derived(fill, 5, derive(5)).1[1][3], 5.0);
        assert_eq!(derivations.get(), 4);
    }
    use super::*;
    use crate::bytecode::text::assemble;
    use crate::ops::ScalarOp;
    use load::{Finish, Slot};

    /// `TEXSHADE_ISA`'s values: every name round-trips, blank is no choice, an unknown
    /// name or a copy the CPU lacks is an error that says which.
    #[test]
    fn forced_isa_names_parse_or_explain() {
        assert_eq!(Isa::parse_forced(None), Ok(None));
        assert_eq!(Isa::parse_forced(Some("  ")), Ok(None));
        for isa in Isa::ALL {
            assert_eq!(Isa::from_name(isa.name()), Some(isa));
            let got = Isa::parse_forced(Some(isa.name()));
            if isa.available() {
                assert_eq!(got, Ok(Some(isa)));
            } else {
                assert!(got.unwrap_err().contains("does not run"), "{isa:?}");
            }
        }
        let err = Isa::parse_forced(Some("sse9")).unwrap_err();
        assert!(
            err.contains("\"sse9\"") && err.contains("portable, avx2, avx512"),
            "{err}"
        );
        assert!(Isa::Portable.allowed() && Isa::detect().allowed());
        assert!(Isa::widest() >= Isa::detect());
    }

    /// Every op and finish, raw moves (copy-propagated), a dead op, a depth compare, a
    /// param, a texgen-style second stage and an unwritten register (reads zero).
    const PROGRAM: &str = "texshade bytecode 1
machine banks 8 regs 8 latency 1 2 3 input 1
texture a
texture s depth
param tint
stage one ii 8 length 12
  const b7r7 = 0.5
  param b6r7 = tint.g
  input @0 texture a set 0 -> b0r0 b1r0 b2r0 b3r0
  input @1 color -> b4r0 b5r0 - -
  input @2 depth set 3 -> b0r1 - - -
  input @3 texture s set 3 -> b1r1 - - -
  @5 mov.raw b0r2, b0r0 | mul.raw b1r2, b1r0, b7r7 | sub.s-1 b2r2, b2r0, b4r0 | le.s0 b3r2, b0r1, b1r1
  @6 mad.s2 b4r2, b0r2, b1r2, b2r2 | neg.s0 b5r2, b5r0 | abs.raw b6r2, b3r0 | min.s0 b7r2, b0r0, b6r7
  @9 max.s1 b0r3, b4r2, b5r2 | select.s0 b1r3, b6r2, b7r2, b3r2 | lt.s0 b2r3, b0r2, b5r0 | add.s8 b3r3, b5r3, b6r2
  @10 gt.s0 b4r3, b0r3, b1r3 | ge.s0 b5r3, b2r3, b7r7 | eq.s0 b6r3, b0r0, b0r2 | ne.s-8 b7r3, b1r0, b1r0
  result @11 -> b0r3 b1r3 b4r3 b3r3
  result @11 -> b5r3 b6r3 b7r3 b2r3
end
stage two ii 4 length 6
  input @0 texture a stage 0 result 1 -> b0r0 b1r0 - b3r0
  input @1 texcoord stage 0 result 0 -> b2r0 - - b4r0
  @2 add.s0 b5r0, b0r0, b2r0 | mov.s0 b6r0, b1r0 | mov.raw b7r0, b4r0
  @3 mul.s1 b0r1, b5r0, b3r0 | sub.s0 b1r1, b7r0, b6r0 | mov.raw b2r1, b0r0
  result @5 -> b0r1 b1r1 b2r1 b7r0
end
output 1
";

    /// Lanes of awkward values: NaN, infinities, signed zeros, subnormals, values just
    /// outside [-1, 1], and a hash of the lane and call.
    struct Awkward;

    fn awkward(seed: u32, i: usize) -> f32 {
        const SPECIAL: [f32; 10] = [
            f32::NAN,
            f32::INFINITY,
            f32::NEG_INFINITY,
            0.0,
            -0.0,
            1e-40,
            -1e-40,
            1.0000001,
            -1.0000001,
            0.5,
        ];
        let h = (i as u32 ^ seed.wrapping_mul(0x9E37_79B9)).wrapping_mul(0x85EB_CA6B);
        let h = h ^ (h >> 13);
        if h.is_multiple_of(5) {
            SPECIAL[(h / 5) as usize % SPECIAL.len()]
        } else {
            (h >> 8) as f32 / (1u32 << 23) as f32 - 1.0
        }
    }

    fn fill(seed: u32, frags: &Range<usize>, out: &mut Lanes4) {
        for (c, lane) in out.iter_mut().enumerate() {
            for (i, x) in lane.iter_mut().enumerate() {
                *x = awkward(seed * 4 + c as u32, frags.start + i);
            }
        }
    }

    impl BatchInputs for Awkward {
        fn coord_set(&self, set: u32, frags: Range<usize>, out: &mut Lanes4) {
            fill(set + 1, &frags, out);
        }
        fn sample(&self, tex: u16, coords: Coords<'_>, frags: Range<usize>, out: &mut Lanes4) {
            fill(100 + tex as u32, &frags, out);
            for c in 0..4 {
                for i in 0..BATCH {
                    out[c][i] += coords[c][i] * 0.25;
                }
            }
        }
        fn sample_depth(&self, tex: u16, coords: Coords<'_>, frags: Range<usize>, out: &mut Lane) {
            let mut all = [[0.0; BATCH]; 4];
            self.sample(tex, coords, frags, &mut all);
            *out = all[0];
        }
        fn light(&self, light: u32, frags: Range<usize>, out: &mut Lanes4) {
            fill(200 + light, &frags, out);
        }
        fn color(&self, frags: Range<usize>, out: &mut Lanes4) {
            fill(300, &frags, out);
        }
        fn param(&self, _param: u16) -> [f32; 4] {
            [0.25, f32::NAN, -3.0, 1.0]
        }
    }

    fn loaded() -> Loaded {
        load(&assemble(PROGRAM).expect("the test program assembles"))
    }

    #[test]
    fn compaction_keeps_its_invariants_and_shrinks_the_slots() {
        let l = loaded();
        let c = load::compact(&l);
        assert!(
            c.slot_count < l.slot_count,
            "{} >= {}",
            c.slot_count,
            l.slot_count
        );
        let pinned: Vec<Slot> = c
            .consts
            .iter()
            .map(|x| x.0)
            .chain(c.params.iter().map(|x| x.0))
            .collect();
        for st in &c.stages {
            for op in &st.ops {
                assert!(op.dst != ZERO && (op.dst as usize) < c.slot_count);
                assert!(!pinned.contains(&op.dst));
                assert!(!op.src.contains(&op.dst), "{op:?}");
                assert!(!(op.op == ScalarOp::Mov && op.finish == Finish::Raw));
            }
            for inp in &st.inputs {
                for s in inp.slots.iter().flatten() {
                    assert!(*s != ZERO && !pinned.contains(s));
                }
            }
        }
    }

    /// The compacted program on every copy of the loop gives the bits of the program as
    /// loaded, on the portable loop, for full and partial batches.
    #[test]
    fn compacted_and_vectorised_runs_match_the_loaded_program() {
        let l = loaded();
        let reference = Vm {
            in_range: slots_in_range(&l),
            program: l.clone(),
            loaded: l.clone(),
            isa: Isa::Portable,
        };
        let n = 3 * BATCH + 5;
        let mut want = vec![[0.0f32; 4]; n];
        reference.run(&Awkward, 7..7 + n, &mut want).unwrap();
        for isa in Isa::ALL.into_iter().filter(|i| i.available()) {
            let vm = Vm::with_isa(l.clone(), isa);
            assert_eq!(vm.isa(), isa);
            let mut got = vec![[0.0f32; 4]; n];
            vm.run(&Awkward, 7..7 + n, &mut got).unwrap();
            for (i, (g, w)) in got.iter().zip(&want).enumerate() {
                assert_eq!(
                    g.map(f32::to_bits),
                    w.map(f32::to_bits),
                    "{isa:?} fragment {i}"
                );
            }
        }
    }

    /// A program that breaks the slot invariants (which `compact` never makes) is not
    /// trusted to the unchecked vector kernels: every copy runs the checked loop.
    #[test]
    fn a_program_outside_the_slot_invariants_runs_the_checked_loop() {
        let mut l = loaded();
        let beyond = l.slot_count as Slot + 5;
        l.stages[0].ops.push(LaneOp {
            op: ScalarOp::Add,
            finish: Finish::Raw,
            dst: beyond,
            src: [1, beyond, 0],
        });
        l.stages[0].ops.push(LaneOp {
            op: ScalarOp::Mul,
            finish: Finish::Clamp,
            dst: 3,
            src: [3, 3, 0],
        });
        assert!(!slots_in_range(&l));
        let n = BATCH + 9;
        let run = |isa: Isa| {
            let vm = Vm {
                in_range: slots_in_range(&l),
                program: l.clone(),
                loaded: l.clone(),
                isa,
            };
            let mut out = vec![[0.0f32; 4]; n];
            vm.run(&Awkward, 0..n, &mut out).unwrap();
            out
        };
        let want = run(Isa::Portable);
        for isa in Isa::ALL.into_iter().filter(|i| i.available()) {
            assert_eq!(run(isa), want, "{isa:?}");
        }
    }

    /// Clamps that cannot change a value are dropped, and only those: products, min,
    /// max and comparisons of clamped inputs and in-range constants lose theirs; a
    /// product with a depth (unclamped), a raw sum or an out-of-range constant keeps
    /// it, as do scaled finishes. The program runs to the same bits on every copy.
    #[test]
    fn only_clamps_of_finished_values_are_dropped() {
        const CLAMPS: &str = "texshade bytecode 1
machine banks 8 regs 8 latency 1 2 3 input 1
texture a
texture s depth
stage one ii 8 length 8
  const b7r7 = 0.5
  const b6r7 = 2
  input @0 texture a set 0 -> b0r0 b1r0 b2r0 b3r0
  input @1 texture s set 1 -> b4r0 - - -
  @2 mul.s0 b0r1, b0r0, b1r0 | mul.s0 b1r1, b2r0, b4r0 | add.raw b2r1, b0r0, b1r0 | lt.s0 b3r1, b4r0, b3r0 | mul.s0 b4r1, b3r0, b7r7 | mul.s0 b5r1, b3r0, b6r7
  @4 mul.s0 b0r2, b2r1, b0r1 | min.s0 b1r2, b0r1, b3r1 | mul.s1 b2r2, b0r1, b4r1 | max.s0 b3r2, b1r1, b5r1
  result @6 -> b0r2 b1r2 b2r2 b3r2
end
output 0
";
        let l = load(&assemble(CLAMPS).expect("the clamp program assembles"));
        let c = load::compact(&l);
        let d = load::drop_identity_clamps(&c);
        let finishes = |p: &Loaded| -> Vec<(ScalarOp, Finish)> {
            p.stages[0].ops.iter().map(|o| (o.op, o.finish)).collect()
        };
        let (before, after) = (finishes(&c), finishes(&d));
        assert_eq!(before.len(), 10, "{before:?}");
        let dropped: Vec<usize> = (0..before.len())
            .filter(|&i| before[i].1 != after[i].1)
            .collect();
        for &i in &dropped {
            assert_eq!((before[i].1, after[i].1), (Finish::Clamp, Finish::Raw));
        }
        let names = |ix: &[usize]| -> Vec<ScalarOp> { ix.iter().map(|&i| before[i].0).collect() };
        // a.r * a.g, a.a * 0.5, a.a < depth, min of two of those, max of two clamped.
        let mut got = names(&dropped);
        got.sort();
        let mut want = vec![
            ScalarOp::Mul,
            ScalarOp::Mul,
            ScalarOp::Min,
            ScalarOp::Max,
            ScalarOp::Cmp(crate::ops::Cmp::Lt),
        ];
        want.sort();
        assert_eq!(got, want, "{before:?} -> {after:?}");
        // The kept ones: a.b * depth, a.a * 2, (a.r + a.g) * a.r a.g; and the scale.
        let kept = after.iter().filter(|f| f.1 == Finish::Clamp).count();
        assert_eq!(kept, 3, "{after:?}");
        assert!(after.iter().any(|f| matches!(f.1, Finish::Scale(_))));

        let reference = Vm {
            in_range: slots_in_range(&l),
            program: l.clone(),
            loaded: l.clone(),
            isa: Isa::Portable,
        };
        let n = 2 * BATCH + 3;
        let mut want = vec![[0.0f32; 4]; n];
        reference.run(&Awkward, 3..3 + n, &mut want).unwrap();
        for isa in Isa::ALL.into_iter().filter(|i| i.available()) {
            let vm = Vm::with_isa(l.clone(), isa);
            assert_eq!(finishes(vm.compacted()), after);
            let mut got = vec![[0.0f32; 4]; n];
            vm.run(&Awkward, 3..3 + n, &mut got).unwrap();
            for (i, (g, w)) in got.iter().zip(&want).enumerate() {
                assert_eq!(g.map(f32::to_bits), w.map(f32::to_bits), "{isa:?} {i}");
            }
        }
    }

    /// Inputs held as columns (as a rasterised batch holds them), lending their rows in
    /// place when `lend` is set; light 1's third column and the colour's second are
    /// missing (they read zeros).
    struct Columns {
        cols: Vec<[Vec<f32>; 4]>,
        lend: bool,
    }

    impl Columns {
        const SET: usize = 0;
        const LIGHT: usize = 1;
        const COLOR: usize = 2;

        fn new(n: usize, lend: bool) -> Columns {
            let col = |seed: u32, len: usize| (0..len).map(|i| awkward(seed, i)).collect();
            Columns {
                cols: vec![
                    std::array::from_fn(|c| col(10 + c as u32, n)),
                    [col(20, n), col(21, n), Vec::new(), col(23, n)],
                    [col(30, n), col(31, n / 2), col(32, n), col(33, n)],
                ],
                lend,
            }
        }

        /// As the pipeline copies rows: a column shorter than the rows reads zeros.
        fn copy(&self, which: usize, frags: Range<usize>, out: &mut Lanes4) {
            let n = frags.len();
            for (lane, col) in out.iter_mut().zip(&self.cols[which]) {
                match col.get(frags.clone()) {
                    Some(src) => lane[..n].copy_from_slice(src),
                    None => lane[..n].fill(0.0),
                }
            }
        }

        fn lent(&self, which: usize, frags: Range<usize>) -> Option<[Option<&Lane>; 4]> {
            if !self.lend || frags.len() != BATCH {
                return None;
            }
            let row = |c: usize| -> Option<&Lane> {
                self.cols[which][c].get(frags.clone())?.try_into().ok()
            };
            Some([row(0), row(1), row(2), row(3)])
        }
    }

    impl BatchInputs for Columns {
        fn coord_set(&self, _set: u32, frags: Range<usize>, out: &mut Lanes4) {
            self.copy(Columns::SET, frags, out);
        }
        fn sample(&self, tex: u16, coords: Coords<'_>, frags: Range<usize>, out: &mut Lanes4) {
            Awkward.sample(tex, coords, frags, out);
        }
        fn sample_depth(&self, tex: u16, coords: Coords<'_>, frags: Range<usize>, out: &mut Lane) {
            Awkward.sample_depth(tex, coords, frags, out);
        }
        fn light(&self, _light: u32, frags: Range<usize>, out: &mut Lanes4) {
            self.copy(Columns::LIGHT, frags, out);
        }
        fn color(&self, frags: Range<usize>, out: &mut Lanes4) {
            self.copy(Columns::COLOR, frags, out);
        }
        fn param(&self, param: u16) -> [f32; 4] {
            Awkward.param(param)
        }
        fn rows(&self, of: Rows, frags: Range<usize>) -> Option<[Option<&Lane>; 4]> {
            let which = match of {
                Rows::Set(_) => Columns::SET,
                Rows::Light(_) => Columns::LIGHT,
                Rows::Color => Columns::COLOR,
            };
            self.lent(which, frags)
        }
    }

    /// `l` run over `n` fragments of `lent` and of `copied` gives the same bits, on every
    /// copy of the loop the CPU has.
    fn same_bits_lent_and_copied(l: &Loaded, lent: &Columns, copied: &Columns, n: usize) {
        for isa in Isa::ALL.into_iter().filter(|i| i.available()) {
            let vm = Vm::with_isa(l.clone(), isa);
            let mut want = vec![[0.0f32; 4]; n];
            let mut got = vec![[0.0f32; 4]; n];
            vm.run(copied, 0..n, &mut want).unwrap();
            vm.run(lent, 0..n, &mut got).unwrap();
            for (i, (g, w)) in got.iter().zip(&want).enumerate() {
                assert_eq!(g.map(f32::to_bits), w.map(f32::to_bits), "{isa:?} {i}");
            }
        }
    }

    /// Lights, the colour and a texcoord clamped in place from lent rows give the bits of
    /// the copying path, on every copy of the loop, full batches and a partial one.
    #[test]
    fn lent_rows_give_the_bits_of_copied_ones() {
        const LENT: &str = "texshade bytecode 1
machine banks 8 regs 8 latency 1 2 3 input 1
texture a
stage one ii 9 length 9
  input @0 lighting 1 -> b0r0 b1r0 b2r0 b3r0
  input @1 texcoord set 2 -> b4r0 b5r0 b6r0 b7r0
  input @2 color -> b0r1 b1r1 b2r1 -
  input @3 texture a set 2 -> b3r1 b4r1 b5r1 b6r1
  @4 mul.s0 b0r2, b0r0, b4r0 | add.s0 b1r2, b1r0, b5r0 | mul.s1 b2r2, b0r1, b3r1 | mad.s0 b3r2, b3r0, b6r0, b2r1
  @7 add.s0 b4r2, b0r2, b4r1 | sub.s0 b5r2, b1r2, b1r1 | max.s0 b6r2, b2r2, b2r0 | add.s0 b7r2, b3r2, b7r0
  result @8 -> b4r2 b5r2 b6r2 b7r2
end
output 0
";
        let l = load(&assemble(LENT).expect("the lent-rows program assembles"));
        let n = 3 * BATCH + 11;
        let (lent, copied) = (Columns::new(n, true), Columns::new(n, false));
        assert!(lent.rows(Rows::Light(1), 0..BATCH).is_some());
        same_bits_lent_and_copied(&l, &lent, &copied, n);
    }

    /// Lookups, depth comparisons and a texgen'd texcoord at a lent set (full batches)
    /// give the bits of the same at a copied one: the test program's depth and texture
    /// inputs at interpolated sets read the columns in place, its second stage's at the
    /// first's results read the slots' copy, on every copy of the loop.
    #[test]
    fn lookups_at_lent_rows_give_the_bits_of_copied_ones() {
        let l = loaded();
        let n = 3 * BATCH + 11;
        let (lent, copied) = (Columns::new(n, true), Columns::new(n, false));
        assert!(lent.rows(Rows::Set(3), BATCH..2 * BATCH).is_some());
        same_bits_lent_and_copied(&l, &lent, &copied, n);
    }

    /// [`Awkward`], its lookups taking `coords * 0.25` from the memo: the first lookup
    /// after a gather fills it, the rest read it. Counts the fills and the lookups.
    struct Memoising {
        fills: std::sync::atomic::AtomicUsize,
        lookups: std::sync::atomic::AtomicUsize,
    }

    impl BatchInputs for Memoising {
        fn coord_set(&self, set: u32, frags: Range<usize>, out: &mut Lanes4) {
            Awkward.coord_set(set, frags, out);
        }
        fn sample(&self, tex: u16, coords: Coords<'_>, frags: Range<usize>, out: &mut Lanes4) {
            Awkward.sample(tex, coords, frags, out);
        }
        fn sample_memo(
            &self,
            tex: u16,
            coords: Coords<'_>,
            memo: &mut CoordMemo,
            frags: Range<usize>,
            out: &mut Lanes4,
        ) {
            use std::sync::atomic::Ordering::Relaxed;
            self.lookups.fetch_add(1, Relaxed);
            let quarter = memo.get_or_fill(|m| {
                self.fills.fetch_add(1, Relaxed);
                for c in 0..4 {
                    for i in 0..BATCH {
                        m[c][i] = coords[c][i] * 0.25;
                    }
                }
            });
            fill(100 + tex as u32, &frags, out);
            for c in 0..4 {
                for i in 0..BATCH {
                    out[c][i] += quarter[c][i];
                }
            }
        }
        fn sample_depth(&self, tex: u16, coords: Coords<'_>, frags: Range<usize>, out: &mut Lane) {
            Awkward.sample_depth(tex, coords, frags, out);
        }
        fn light(&self, light: u32, frags: Range<usize>, out: &mut Lanes4) {
            Awkward.light(light, frags, out);
        }
        fn color(&self, frags: Range<usize>, out: &mut Lanes4) {
            Awkward.color(frags, out);
        }
        fn param(&self, param: u16) -> [f32; 4] {
            Awkward.param(param)
        }
    }

    /// The memo handed to the lookups lives as long as the coordinates it was made from:
    /// lookups of two sets, a depth compare between them and dependent lookups at a
    /// stage's result give the bits of lookups that compute from the coordinates each
    /// time, on every copy of the loop, full batches and a partial one; and lookups after
    /// the first of a set did read the memo.
    #[test]
    fn lookups_share_a_memo_per_coordinate_set_and_no_further() {
        const SHARED: &str = "texshade bytecode 1
machine banks 8 regs 8 latency 1 2 3 input 1
texture a
texture b
texture s depth
stage one ii 10 length 10
  input @0 texture a set 0 -> b0r0 b1r0 b2r0 b3r0
  input @1 texture b set 0 -> b4r0 b5r0 b6r0 b7r0
  input @2 texture a set 1 -> b0r1 b1r1 b2r1 b3r1
  input @3 texture s set 1 -> b4r1 - - -
  input @4 texture b set 1 -> b5r1 b6r1 b7r1 -
  @6 add.s0 b0r2, b0r0, b4r0 | add.s0 b1r2, b1r0, b5r0 | add.s0 b2r2, b2r0, b6r0 | add.s0 b3r2, b3r0, b7r0 | sub.s0 b4r2, b0r1, b5r1 | sub.s0 b5r2, b1r1, b6r1 | mul.s0 b6r2, b2r1, b7r1 | mul.s0 b7r2, b3r1, b4r1
  @8 add.s0 b0r3, b0r2, b4r2 | add.s0 b1r3, b1r2, b5r2 | add.s0 b2r3, b2r2, b6r2 | add.s0 b3r3, b3r2, b7r2
  result @9 -> b0r3 b1r3 b2r3 b3r3
end
stage two ii 6 length 6
  input @0 texture a stage 0 result 0 -> b0r0 b1r0 b2r0 b3r0
  input @1 texture b stage 0 result 0 -> b4r0 b5r0 b6r0 b7r0
  @3 add.s0 b0r1, b0r0, b4r0 | sub.s0 b1r1, b1r0, b5r0 | mul.s0 b2r1, b2r0, b6r0 | add.s0 b3r1, b3r0, b7r0
  result @5 -> b0r1 b1r1 b2r1 b3r1
end
output 1
";
        use std::sync::atomic::Ordering::Relaxed;
        let l = load(&assemble(SHARED).expect("the shared-memo program assembles"));
        let n = 2 * BATCH + 7;
        for isa in Isa::ALL.into_iter().filter(|i| i.available()) {
            let vm = Vm::with_isa(l.clone(), isa);
            let memo = Memoising {
                fills: 0.into(),
                lookups: 0.into(),
            };
            let mut want = vec![[0.0f32; 4]; n];
            let mut got = vec![[0.0f32; 4]; n];
            vm.run(&Awkward, 5..5 + n, &mut want).unwrap();
            vm.run(&memo, 5..5 + n, &mut got).unwrap();
            for (i, (g, w)) in got.iter().zip(&want).enumerate() {
                assert_eq!(g.map(f32::to_bits), w.map(f32::to_bits), "{isa:?} {i}");
            }
            // Three batches, each: set 0, set 1 and stage 0's result, two lookups apiece.
            let (fills, lookups) = (memo.fills.load(Relaxed), memo.lookups.load(Relaxed));
            assert_eq!((fills, lookups), (9, 18), "{isa:?}");
        }
    }

    #[test]
    fn a_scratch_of_another_program_is_replaced_not_trusted() {
        let vm = Vm::new(&assemble(PROGRAM).expect("assembles"));
        let mut small = Scratch {
            slots: vec![Aligned([0.0; BATCH]); 1],
            coords: Box::new(Aligned([[0.0; BATCH]; 4])),
            memo: Box::new(CoordMemo::new()),
            tmp: Box::new(Aligned([[0.0; BATCH]; 4])),
        };
        let mut a = [[0.0f32; 4]; 4];
        let mut b = [[0.0f32; 4]; 4];
        vm.run_with(&mut small, &Awkward, 0..4, &mut a).unwrap();
        vm.run(&Awkward, 0..4, &mut b).unwrap();
        assert_eq!(a, b);
    }

    #[test]
    fn batch_width_parses_only_sane_powers_of_two() {
        assert_eq!(batch_width(None, 64), 64);
        assert_eq!(batch_width(Some("128"), 64), 128);
        assert_eq!(batch_width(Some("100"), 64), 64);
        assert_eq!(batch_width(Some("4"), 64), 64);
        assert_eq!(batch_width(Some("99999999999999999999"), 64), 64);
        assert_eq!(batch_width(Some("x"), 64), 64);
    }
}
