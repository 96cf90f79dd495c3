//! The sampler kernels: every lookup path of [`Texture::sample`] and
//! [`Texture::sample_depth`], vectorised over the lanes of a batch.
//!
//! A [`Plan`] is picked from the texture's state once per batch call (shape, filter,
//! format, and per level the wrap class of each axis: clamp, power-of-two repeat, any-size
//! repeat; RGBA8 bytes or f32 texels): a few dozen scalar operations, so a texture whose
//! public fields were edited is never sampled with a stale kernel. Then every group of
//! lanes (8 on [`Portable`] and [`super::simd::Avx2`], 16 on [`super::simd::Avx512`]) runs
//! the plan's kernel without a per-lane branch: projection, texel-space position, floor,
//! wrap, gather, blend, all as selects and masks. Each kernel is written once, generic over
//! [`Isa`], and compiled three times.
//!
//! Bit for bit the reference's values, for these reasons:
//!
//! - Positions, fractions and blends are the reference's IEEE operations in its order
//!   (separate multiplies and adds, no FMA); the floor is exact for every float
//!   (`vroundps`/`vrndscaleps` toward -inf), as the reference's is.
//! - Indices are computed on the float floor `f`, exactly, for every value including huge
//!   and infinite ones (the reference works on `f` as an i64 clamped to `±2^40`): clamp
//!   clamps `f` itself to `[0, n - 1]`; power-of-two repeat takes `g - n floor(g / n)` of
//!   `g = clamp(f, ±2^40)` (every step exact: `1 / n` and the products are powers of two
//!   apart, the result an integer below `n`); any-size repeat does the same in f64 with one
//!   correction each way ([`Isa::rem_any`]). `f + 1` is never formed where it could round:
//!   repeat wraps `i + 1` from the wrapped `i`, as the reference's `pair` does.
//! - RGBA8 texels are gathered as words from [`super::PackedRgba8`] (level 0 of `unsigned`
//!   textures made from bytes) and converted by [`Isa::unorm_byte`], exactly `c / 255`;
//!   depth lookups read [`Texture::depths`] (one f32 a texel). Where every lane of a group
//!   reads the same two rows within a few texels (a magnified texture: the peer cases
//!   fig2, clamp and brdf), bilinear lookups copy the `[f32; 4]` texels themselves out of
//!   two rows' loads ([`Isa::window_f32`]: no gather, no conversion, and signed or float
//!   texels alike; bilinear environment lookups on one face too); nearest and depth lookups
//!   of one row take one or two loads ([`Isa::window_row`]). The AVX-512 and AVX2 copies
//!   have the windows (AVX2's in `avx2.rs`), the portable copy gathers.
//! - Trilinear lookups evaluate each level some live lane reads once for the whole group
//!   and pick per lane (a group almost always reads two levels), then blend where the LOD
//!   has a fraction and keep the lower level's value bit for bit where it has none (the
//!   reference returns it without the blend). The plan holds the levels up to the one
//!   above the batch's largest LOD only, and the levels a group reads are found from
//!   masks, not a scan of stored lanes (each was about 5 % of the peer mip case's frame).
//!   Levels above 0 stay f32 texels: they are not functions of the bytes' sum (so not
//!   storable as exact integers), see `docs/perf.md`, "The level of detail".
//!
//! The tests in `sweep` run every plan on every copy the CPU has against the reference.

// Channels and lanes index several arrays at once.
#![allow(clippy::needless_range_loop)]

#[cfg(target_arch = "x86_64")]
use super::simd::{Avx2, Avx512};
use super::simd::{Isa, IsaKind, Portable};
use super::{Filter, Format, Level, Shape, Texture, Wrap};
use std::mem::MaybeUninit;

/// `2^40`: the reference clamps its integer indices to `±2^40`.
const LIMIT: f32 = 1_099_511_627_776.0;
/// Levels a texture can have: 16384 on a side is 15.
const MAX_LEVELS: usize = 16;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum AxisWrap {
    /// Clamp to edge (also `Border` for colour lookups).
    Clamp,
    /// Repeat, the side a power of two.
    Pow2,
    /// Repeat, any side.
    Any,
}

/// One axis of a level: its size and wrap.
#[derive(Clone, Copy, Debug)]
struct Axis {
    wrap: AxisWrap,
    size: f32,
    last: f32,
    n: i32,
    /// `1 / n` for [`AxisWrap::Pow2`], else unused.
    inv: f32,
    /// `1 / n` in f64 for [`AxisWrap::Any`], else unused.
    inv64: f64,
}

impl Axis {
    fn new(n: u32, wrap: Wrap) -> Axis {
        let wrap = match wrap {
            Wrap::Clamp | Wrap::Border => AxisWrap::Clamp,
            Wrap::Repeat if n.is_power_of_two() => AxisWrap::Pow2,
            Wrap::Repeat => AxisWrap::Any,
        };
        // Only the wrap that reads a reciprocal pays its division (a plan is made per
        // batch call; clamp, as the BRDF factors have it, reads none). `1 / 2^k` is exact.
        let (inv, inv64) = match wrap {
            AxisWrap::Clamp => (0.0, 0.0),
            AxisWrap::Pow2 => (f32::from_bits((127 - n.trailing_zeros()) << 23), 0.0),
            AxisWrap::Any => (0.0, 1.0 / n as f64),
        };
        Axis {
            wrap,
            size: n as f32,
            last: (n - 1) as f32,
            n: n as i32,
            inv,
            inv64,
        }
    }
}

/// Where a level's texels are gathered from.
#[derive(Clone, Copy, Debug)]
enum Texels {
    /// `[f32; 4]` texels, `w` to a row.
    F32(*const f32),
    /// One f32 a texel ([`Texture::depths`]), `w` to a row: depth lookups read these, a
    /// colour lookup its `[f32; 4]` texels (`LevelPlan::f32s`).
    Depth(*const f32),
    /// RGBA8 words ([`super::PackedRgba8`]), `pitch` to a row; `paired` when the padding
    /// was built for the texture's wrap, so a bilinear footprint is two 64-bit reads.
    Rgba8 {
        words: *const u32,
        pitch: i32,
        paired: bool,
    },
}

/// A level's sampling constants. Invariant (checked by [`LevelPlan::new`]): every texel
/// `(i, j)` with `i < x.n`, `j < y.n` is readable at `texels`.
#[derive(Clone, Copy, Debug)]
struct LevelPlan {
    x: Axis,
    y: Axis,
    texels: Texels,
    /// The level's `[f32; 4]` texels, `x.n` to a row, whatever `texels` gathers from (the
    /// reference's own values, for [`Isa::window_f32`]).
    f32s: *const f32,
    /// Trilinear levels above 0: the channel planes ([`super::mip`]) and the floats from
    /// one to the next; null where there are none.
    planes: *const f32,
    stride: usize,
}

impl LevelPlan {
    /// `None` when the level's texels are not `width * height` (an edited texture): the
    /// caller then takes the reference, which reads such a texture without panicking.
    #[inline(always)]
    fn new(tex: &Texture, index: usize, wrap: Wrap) -> Option<LevelPlan> {
        let level: &Level = &tex.levels[index];
        let (w, h) = (level.width, level.height);
        if w == 0 || h == 0 || level.texels.len() != w as usize * h as usize {
            return None;
        }
        let packed = tex.packed.as_ref().filter(|p| {
            index == 0
                && matches!(tex.format, Format::Unsigned | Format::Depth)
                && p.width == w
                && p.height == h
                && p.pitch == w + 1
                && p.texels.len() == p.pitch as usize * (h as usize + 1)
        });
        let depths = tex.depths.as_ref().filter(|d| {
            index == 0 && tex.format == Format::Depth && d.len() == w as usize * h as usize
        });
        let texels = match packed {
            _ if depths.is_some() => Texels::Depth(depths?.as_ptr()),
            Some(p) => Texels::Rgba8 {
                words: p.texels.as_ptr(),
                pitch: p.pitch as i32,
                paired: (p.wrap == Wrap::Repeat) == (wrap == Wrap::Repeat),
            },
            None => Texels::F32(level.texels.as_ptr() as *const f32),
        };
        let (planes, stride) = match tex.planes.as_ref().and_then(|p| p.level(index, w, h)) {
            Some(p) if matches!(texels, Texels::F32(_)) => (p.data.as_ptr(), p.stride()),
            _ => (std::ptr::null(), 0),
        };
        Some(LevelPlan {
            x: Axis::new(w, wrap),
            y: Axis::new(h, wrap),
            texels,
            f32s: level.texels.as_ptr() as *const f32,
            planes,
            stride,
        })
    }
}

/// What a colour lookup of the texture does.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum Kind {
    Nearest,
    Bilinear,
    Trilinear,
    /// An environment map looked up by direction ([`super::shape`]).
    Env {
        cube: bool,
        nearest: bool,
    },
    /// Reads 0 (an environment map too small to have a face).
    Zero,
}

/// A texture's lookup kernel and constants, picked from its state.
pub(super) struct Plan {
    pub(super) kind: Kind,
    /// Levels `0..count` are initialised (a plan is made per batch call: writing all
    /// sixteen showed in profiles).
    levels: [MaybeUninit<LevelPlan>; MAX_LEVELS],
    count: usize,
    /// Trilinear lookups: the texture's top level, which clamps the LOD (levels above
    /// the batch's largest LOD are not planned: [`trilinear_levels`]).
    top: i32,
    /// Environment maps: the side of a bordered face, and level 0's f32 texels.
    side: i32,
    env: *const f32,
    /// Depth lookups: `+inf` outside the map ([`Wrap::Border`]).
    border: bool,
}

/// An array of uninitialised level plans, written by no instruction.
#[inline(always)]
fn uninit_levels() -> [MaybeUninit<LevelPlan>; MAX_LEVELS] {
    // SAFETY: an array of `MaybeUninit` needs no initialisation.
    unsafe { MaybeUninit::<[MaybeUninit<LevelPlan>; MAX_LEVELS]>::uninit().assume_init() }
}

impl Plan {
    /// Level `l` (below `count`, which the kernels keep to).
    #[inline(always)]
    fn level(&self, l: usize) -> &LevelPlan {
        assert!(l < self.count);
        // SAFETY: levels below `count` are initialised (`colour`, `depth`).
        unsafe { self.levels[l].assume_init_ref() }
    }

    fn empty(kind: Kind) -> Plan {
        Plan {
            kind,
            // One uninitialised array, not sixteen uninitialised elements: LLVM merged
            // those with the zeroed fields below into a memset of the whole plan
            // (1688 bytes per batch call, 1.6 % of the peer shadow case in callgrind).
            levels: uninit_levels(),
            count: 0,
            top: 0,
            side: 0,
            env: std::ptr::null(),
            border: false,
        }
    }

    /// A plan with no level yet, to fill in place with [`Plan::colour_for`] or
    /// [`Plan::depth`] (a plan is a kilobyte and a half: returned by value it was copied,
    /// which showed in profiles).
    pub(super) fn new() -> Plan {
        Plan::empty(Kind::Zero)
    }

    /// Fills in the plan of [`Texture::sample`] for `tex`, for the lookups of lanes
    /// `0..n` at levels of detail `lod` ([`sample`]'s; a trilinear plan holds only the
    /// levels those can read, every level with `None`); `false` where only the reference
    /// can read it (texel arrays that do not match the sizes).
    pub(super) fn colour_for(&mut self, tex: &Texture, lod: Option<(&[f32], usize)>) -> bool {
        self.count = 0;
        self.fill_colour(tex, lod).is_some()
    }

    fn fill_colour(&mut self, tex: &Texture, lod: Option<(&[f32], usize)>) -> Option<()> {
        let base = tex.levels.first()?;
        if tex.shape != Shape::Flat {
            let side = base.width as usize;
            if side < 3 {
                self.kind = Kind::Zero;
                return Some(());
            }
            let faces = if tex.shape == Shape::Cube { 6 } else { 2 };
            if base.texels.len() < faces * side * side || side > super::MAX_TEXTURE_SIDE as usize {
                return None;
            }
            self.kind = Kind::Env {
                cube: tex.shape == Shape::Cube,
                nearest: tex.filter == Filter::Nearest,
            };
            self.side = side as i32;
            self.env = base.texels.as_ptr() as *const f32;
            return Some(());
        }
        let kind = match tex.filter {
            _ if tex.format == Format::Depth => Kind::Nearest,
            Filter::Nearest => Kind::Nearest,
            Filter::Bilinear => Kind::Bilinear,
            Filter::Trilinear if tex.levels.len() > 1 => Kind::Trilinear,
            Filter::Trilinear => Kind::Bilinear,
        };
        let count = if kind == Kind::Trilinear {
            trilinear_levels(tex.levels.len(), lod)
        } else {
            1
        };
        if tex.levels.len() > MAX_LEVELS {
            return None;
        }
        self.kind = kind;
        self.top = tex.levels.len() as i32 - 1;
        for l in 0..count {
            self.levels[l] = MaybeUninit::new(LevelPlan::new(tex, l, tex.wrap)?);
            self.count = l + 1;
        }
        Some(())
    }

    /// Fills in the plan of [`Texture::sample_depth`]: the nearest texel of level 0.
    pub(super) fn depth(&mut self, tex: &Texture) -> bool {
        self.count = 0;
        self.kind = Kind::Nearest;
        self.border = tex.wrap == Wrap::Border;
        let Some(level) = tex
            .levels
            .first()
            .and_then(|_| LevelPlan::new(tex, 0, tex.wrap))
        else {
            return false;
        };
        self.levels[0] = MaybeUninit::new(level);
        self.count = 1;
        true
    }
}

/// How many levels (from 0) trilinear lookups of lanes `0..n` at `lod` read, of a
/// texture's `levels`: up to the level above the largest LOD, as [`trilinear`] picks them
/// (NaN reads level 0, lanes past the column's end too; `None`: every level). A plan of
/// every level cost 5 % of the peer mip case's frame (eleven levels, four reciprocals
/// each, per batch call), where a batch reads two.
fn trilinear_levels(levels: usize, lod: Option<(&[f32], usize)>) -> usize {
    let Some((lod, n)) = lod else {
        return levels;
    };
    let top = levels.saturating_sub(1) as f32;
    // The largest positive value (NaN and the rest read level 0) by its bits, which
    // order positive floats as integers do: a max of i32 lanes vectorises even in this
    // baseline-x86-64 function, where a fold of `f32::max` (2.5 % of the peer mip frame)
    // or a float-to-int conversion per lane (7.7 %) did not.
    let bits = lod[..n.min(lod.len())]
        .iter()
        .map(|&l| if l > 0.0 { l.to_bits() as i32 } else { 0 })
        .max()
        .unwrap_or(0);
    let most = f32::from_bits(bits as u32).min(top);
    (most as usize + 2).min(levels)
}

/// Colour lookups of lanes `0..n` (`n <= N`) on the copy `isa` (which the CPU runs:
/// [`IsaKind::available`]); `lod` as [`Texture::sample_lanes`] takes it. Lanes `n..` of
/// `out` are left alone.
pub(super) fn sample<const N: usize>(
    isa: IsaKind,
    plan: &Plan,
    coords: [&[f32; N]; 4],
    n: usize,
    lod: Option<&[f32]>,
    out: &mut [[f32; N]; 4],
) {
    let n = n.min(N);
    let mut copy = None;
    let mut lods: Option<&[f32; N]> = None;
    if plan.kind == Kind::Trilinear {
        // A full batch's levels of detail are read where they lie; otherwise the lanes
        // past the column's end (or past `n`) read 0 from a copy.
        lods = lod
            .filter(|_| n == N)
            .and_then(|src| src.get(..N))
            .and_then(|src| src.try_into().ok());
        if lods.is_none() {
            let mut l = [0.0f32; N];
            if let Some(src) = lod {
                let k = src.len().min(n);
                l[..k].copy_from_slice(&src[..k]);
            }
            lods = Some(&*copy.insert(l));
        }
    }
    match isa {
        // SAFETY: the portable copy needs no CPU feature; the plan's invariants keep every
        // gather inside the texels.
        IsaKind::Portable => unsafe { colour::<Portable, N>(plan, coords, n, lods, out) },
        #[cfg(target_arch = "x86_64")]
        // SAFETY: `isa` is a copy the CPU runs (the caller's contract).
        IsaKind::Avx2 => unsafe {
            match plan.kind {
                Kind::Bilinear => bilinear_avx2(plan, coords, n, out),
                _ => colour_avx2(plan, coords, n, lods, out),
            }
        },
        #[cfg(target_arch = "x86_64")]
        // SAFETY: as above.
        IsaKind::Avx512 => unsafe { colour_avx512(plan, coords, n, lods, out) },
        #[cfg(not(target_arch = "x86_64"))]
        // SAFETY: as the portable copy.
        _ => unsafe { colour::<Portable, N>(plan, coords, n, lods, out) },
    }
}

/// Depth lookups of lanes `0..n` with a [`Plan::depth`], on the copy `isa`.
pub(super) fn sample_depth<const N: usize>(
    isa: IsaKind,
    plan: &Plan,
    coords: [&[f32; N]; 4],
    n: usize,
    out: &mut [f32; N],
) {
    let n = n.min(N);
    match isa {
        // SAFETY: as in [`sample`].
        IsaKind::Portable => unsafe { depth::<Portable, N>(plan, coords, n, out) },
        #[cfg(target_arch = "x86_64")]
        // SAFETY: as in [`sample`].
        IsaKind::Avx2 => unsafe { depth_avx2(plan, coords, n, out) },
        #[cfg(target_arch = "x86_64")]
        // SAFETY: as in [`sample`].
        IsaKind::Avx512 => unsafe { depth_avx512(plan, coords, n, out) },
        #[cfg(not(target_arch = "x86_64"))]
        // SAFETY: as in [`sample`].
        _ => unsafe { depth::<Portable, N>(plan, coords, n, out) },
    }
}

/// [`project`] of lanes `0..n` (`n <= N`) of `coords` into `out` as `(u, v, 0, 1)`, on
/// the copy `isa` (which the CPU runs); lanes from `n` up to the end of their group are
/// written too (from whatever `coords` holds there), the rest left alone. What a flat
/// texture's lookups at `coords` read, computed once for all of them
/// ([`Texture::project_lanes`]).
pub(super) fn project_lanes<const N: usize>(
    isa: IsaKind,
    coords: [&[f32; N]; 4],
    n: usize,
    out: &mut [[f32; N]; 4],
) {
    let n = n.min(N);
    match isa {
        // SAFETY: the portable copy needs no CPU feature.
        IsaKind::Portable => unsafe { projected::<Portable, N>(coords, n, out) },
        #[cfg(target_arch = "x86_64")]
        // SAFETY: `isa` is a copy the CPU runs (the caller's contract).
        IsaKind::Avx2 => unsafe { projected_avx2(coords, n, out) },
        #[cfg(target_arch = "x86_64")]
        // SAFETY: as above.
        IsaKind::Avx512 => unsafe { projected_avx512(coords, n, out) },
        #[cfg(not(target_arch = "x86_64"))]
        // SAFETY: as the portable copy.
        _ => unsafe { projected::<Portable, N>(coords, n, out) },
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn projected_avx2<const N: usize>(
    coords: [&[f32; N]; 4],
    n: usize,
    out: &mut [[f32; N]; 4],
) {
    projected::<Avx2, N>(coords, n, out)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx512bw,avx2,fma")]
unsafe fn projected_avx512<const N: usize>(
    coords: [&[f32; N]; 4],
    n: usize,
    out: &mut [[f32; N]; 4],
) {
    projected::<Avx512, N>(coords, n, out)
}

#[inline(always)]
unsafe fn projected<S: Isa, const N: usize>(
    coords: [&[f32; N]; 4],
    n: usize,
    out: &mut [[f32; N]; 4],
) {
    let (zero, one) = (S::splat(0.0), S::splat(1.0));
    let mut i = 0;
    while i < n {
        let live = (N - i).min(S::W);
        let s = load::<S, N>(coords[0], i);
        let t = load::<S, N>(coords[1], i);
        let q = load::<S, N>(coords[3], i);
        let (u, v) = project::<S>(s, t, q);
        for (o, v) in out.iter_mut().zip([u, v, zero, one]) {
            store::<S, N>(o, i, live, v);
        }
        i += S::W;
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn colour_avx2<const N: usize>(
    plan: &Plan,
    coords: [&[f32; N]; 4],
    n: usize,
    lod: Option<&[f32; N]>,
    out: &mut [[f32; N]; 4],
) {
    colour::<Avx2, N>(plan, coords, n, lod, out)
}

/// The AVX2 copy's loop for bilinear lookups, compiled on its own (`inline(never)`) and
/// running two groups of eight lanes a step.
///
/// One group at a time the AVX2 pass is latency-bound: a magnified group's window,
/// permutes and blend are one chain of some 200 instructions, about as many as the core
/// keeps in flight. Two independent groups a step, both windows taken before either blend,
/// ran the peer clamp and brdf frames 7 % faster (alternated runs on a quiet machine,
/// `docs/perf.md`, session 10). It is a function of its own because inside the loop of
/// every kind the second group's registers slowed the other kinds' code. The same step
/// was no faster for environment and depth lookups and 2-6 % slower for trilinear ones
/// and the tuned RGBA8 blend ([`super::lanes`]), so those stay one group at a time.
/// Every value is the one-group loop's: the same functions of the same lanes.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
#[inline(never)]
unsafe fn bilinear_avx2<const N: usize>(
    plan: &Plan,
    coords: [&[f32; N]; 4],
    n: usize,
    out: &mut [[f32; N]; 4],
) {
    type S = Avx2;
    let level = plan.level(0);
    let at = |k: usize, i: usize| load::<S, N>(coords[k], i);
    let mut i = 0;
    while i + 2 * S::W <= n {
        let j = i + S::W;
        let (u0, v0) = project::<S>(at(0, i), at(1, i), at(3, i));
        let (u1, v1) = project::<S>(at(0, j), at(1, j), at(3, j));
        let (a, b) = (footprint::<S>(level, u0, v0), footprint::<S>(level, u1, v1));
        let wa = S::window_f32(level.f32s, level.x.n, a.i, a.j);
        let wb = S::window_f32(level.f32s, level.x.n, b.i, b.j);
        let (va, vb) = match (wa, wb) {
            (Some(ta), Some(tb)) => (blend::<S>(ta, a.ax, a.ay), blend::<S>(tb, b.ax, b.ay)),
            _ => (bilinear::<S>(level, u0, v0), bilinear::<S>(level, u1, v1)),
        };
        store4::<S, N>(out, i, S::W, va);
        store4::<S, N>(out, j, S::W, vb);
        i += 2 * S::W;
    }
    while i < n {
        let (u, v) = project::<S>(at(0, i), at(1, i), at(3, i));
        store4::<S, N>(out, i, (n - i).min(S::W), bilinear::<S>(level, u, v));
        i += S::W;
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx512bw,avx2,fma")]
unsafe fn colour_avx512<const N: usize>(
    plan: &Plan,
    coords: [&[f32; N]; 4],
    n: usize,
    lod: Option<&[f32; N]>,
    out: &mut [[f32; N]; 4],
) {
    colour::<Avx512, N>(plan, coords, n, lod, out)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn depth_avx2<const N: usize>(
    plan: &Plan,
    coords: [&[f32; N]; 4],
    n: usize,
    out: &mut [f32; N],
) {
    depth::<Avx2, N>(plan, coords, n, out)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx512bw,avx2,fma")]
unsafe fn depth_avx512<const N: usize>(
    plan: &Plan,
    coords: [&[f32; N]; 4],
    n: usize,
    out: &mut [f32; N],
) {
    depth::<Avx512, N>(plan, coords, n, out)
}

/// Lanes `i..i + W` of `a`, zeros past its end.
#[inline(always)]
unsafe fn load<S: Isa, const N: usize>(a: &[f32; N], i: usize) -> S::F {
    if i + S::W <= N {
        S::load(a.as_ptr().add(i))
    } else {
        let mut buf = [0.0f32; 16];
        buf[..N - i].copy_from_slice(&a[i..]);
        S::load(buf.as_ptr())
    }
}

/// `v` into lanes `i..i + live` of `a` (`live <= W`, `i + live <= N`), the rest untouched.
#[inline(always)]
unsafe fn store<S: Isa, const N: usize>(a: &mut [f32; N], i: usize, live: usize, v: S::F) {
    if live == S::W {
        S::store(a.as_mut_ptr().add(i), v)
    } else {
        let mut buf = [0.0f32; 16];
        S::store(buf.as_mut_ptr(), v);
        a[i..i + live].copy_from_slice(&buf[..live]);
    }
}

/// The four channels `v` into lanes `i..i + live` of `out` ([`store`]).
#[inline(always)]
unsafe fn store4<S: Isa, const N: usize>(
    out: &mut [[f32; N]; 4],
    i: usize,
    live: usize,
    v: [S::F; 4],
) {
    for (o, v) in out.iter_mut().zip(v) {
        store::<S, N>(o, i, live, v);
    }
}

#[inline(always)]
unsafe fn colour<S: Isa, const N: usize>(
    plan: &Plan,
    coords: [&[f32; N]; 4],
    n: usize,
    lod: Option<&[f32; N]>,
    out: &mut [[f32; N]; 4],
) {
    let mut i = 0;
    while i < n {
        let live = (n - i).min(S::W);
        let s = load::<S, N>(coords[0], i);
        let t = load::<S, N>(coords[1], i);
        let v = match plan.kind {
            Kind::Env { cube, nearest } => {
                let r = load::<S, N>(coords[2], i);
                env::<S>(plan, cube, nearest, s, t, r)
            }
            Kind::Zero => [S::splat(0.0); 4],
            kind => {
                let q = load::<S, N>(coords[3], i);
                let (u, v) = project::<S>(s, t, q);
                match (kind, lod) {
                    (Kind::Nearest, _) => nearest::<S>(plan.level(0), u, v),
                    (Kind::Trilinear, Some(l)) => {
                        trilinear::<S>(plan, u, v, load::<S, N>(l, i), live)
                    }
                    _ => bilinear::<S>(plan.level(0), u, v),
                }
            }
        };
        for (o, v) in out.iter_mut().zip(v) {
            store::<S, N>(o, i, live, v);
        }
        i += S::W;
    }
}

#[inline(always)]
unsafe fn depth<S: Isa, const N: usize>(
    plan: &Plan,
    coords: [&[f32; N]; 4],
    n: usize,
    out: &mut [f32; N],
) {
    let level = plan.level(0);
    let (zero, one) = (S::splat(0.0), S::splat(1.0));
    let mut i = 0;
    while i < n {
        let live = (n - i).min(S::W);
        let s = load::<S, N>(coords[0], i);
        let t = load::<S, N>(coords[1], i);
        let q = load::<S, N>(coords[3], i);
        let (u, v) = project::<S>(s, t, q);
        let (x, y) = (
            S::mul(u, S::splat(level.x.size)),
            S::mul(v, S::splat(level.y.size)),
        );
        let ii = wrap_one::<S>(&level.x, S::floor(x));
        let jj = wrap_one::<S>(&level.y, S::floor(y));
        let mut d = fetch::<S>(level, ii, jj, 1)[0];
        if plan.border {
            // `!(q > 0 && q finite)`, or (s/q, t/q) outside [0, 1]^2 (NaN included): +inf.
            let (bu, bv) = (S::div(s, q), S::div(t, q));
            let ok = S::and_m(S::gt(q, zero), S::finite(q));
            let inside_u = S::and_m(S::ge(bu, zero), S::le(bu, one));
            let inside_v = S::and_m(S::ge(bv, zero), S::le(bv, one));
            let ok = S::and_m(ok, S::and_m(inside_u, inside_v));
            d = S::sel(ok, d, S::splat(f32::INFINITY));
        }
        store::<S, N>(out, i, live, d);
        i += S::W;
    }
}

/// `(s/q, t/q)` where `q` is finite, not 0 and not 1, else `(s, t)`; non-finite results
/// read 0 (the reference's `project`). The divisions are skipped when no lane needs them.
#[inline(always)]
unsafe fn project<S: Isa>(s: S::F, t: S::F, q: S::F) -> (S::F, S::F) {
    let (zero, one) = (S::splat(0.0), S::splat(1.0));
    let divide = S::and_m(S::finite(q), S::and_m(S::ne(q, zero), S::ne(q, one)));
    let (u, v) = if S::bits(divide) != 0 {
        (
            S::sel(divide, S::div(s, q), s),
            S::sel(divide, S::div(t, q), t),
        )
    } else {
        (s, t)
    };
    (S::sel(S::finite(u), u, zero), S::sel(S::finite(v), v, zero))
}

#[inline(always)]
unsafe fn limit<S: Isa>(f: S::F) -> S::F {
    S::max(S::min(f, S::splat(LIMIT)), S::splat(-LIMIT))
}

/// The index along `a` of the texel at integral position `f` (a floor).
#[inline(always)]
unsafe fn wrap_one<S: Isa>(a: &Axis, f: S::F) -> S::I {
    match a.wrap {
        AxisWrap::Clamp => S::to_i(S::min(S::max(f, S::splat(0.0)), S::splat(a.last))),
        AxisWrap::Pow2 => {
            let g = limit::<S>(f);
            let q = S::floor(S::mul(g, S::splat(a.inv)));
            S::to_i(S::sub(g, S::mul(q, S::splat(a.size))))
        }
        AxisWrap::Any => S::rem_any(limit::<S>(f), a.n, a.inv64),
    }
}

/// The indices of the texels at `f` and `f + 1`.
#[inline(always)]
unsafe fn wrap_pair<S: Isa>(a: &Axis, f: S::F) -> (S::I, S::I) {
    let i0 = wrap_one::<S>(a, f);
    let one = S::splat_i(1);
    let i1 = match a.wrap {
        AxisWrap::Clamp => {
            let g = S::add(f, S::splat(1.0));
            S::to_i(S::min(S::max(g, S::splat(0.0)), S::splat(a.last)))
        }
        AxisWrap::Pow2 => S::and_i(S::add_i(i0, one), S::splat_i(a.n - 1)),
        AxisWrap::Any => {
            let i1 = S::add_i(i0, one);
            S::sel_i(S::eq_i(i1, S::splat_i(a.n)), S::splat_i(0), i1)
        }
    };
    (i0, i1)
}

/// The first `C` channels of texels `(i, j)` of a level.
#[inline(always)]
unsafe fn fetch<S: Isa>(l: &LevelPlan, i: S::I, j: S::I, channels: usize) -> [S::F; 4] {
    let zero = S::splat(0.0);
    let mut o = [zero; 4];
    match l.texels {
        Texels::F32(p) => {
            let k = S::add_i(S::mul_small(j, S::splat_i(l.x.n)), i);
            let k2 = S::add_i(k, k);
            let k4 = S::add_i(k2, k2);
            if channels == 1 {
                o[0] = S::gather_f(p, k4);
            } else {
                o = texel_f32::<S>(p, k4);
            }
        }
        Texels::Depth(p) if channels == 1 => {
            o[0] = S::cast_f(words_at::<S>(p as *const u32, l.x.n, i, j));
        }
        Texels::Depth(_) => {
            let k = S::add_i(S::mul_small(j, S::splat_i(l.x.n)), i);
            let k2 = S::add_i(k, k);
            o = texel_f32::<S>(l.f32s, S::add_i(k2, k2));
        }
        Texels::Rgba8 { words, pitch, .. } => {
            let w = words_at::<S>(words, pitch, i, j);
            for (c, o) in o.iter_mut().enumerate().take(channels) {
                *o = S::unorm_byte(w, c as u32);
            }
        }
    }
    o
}

/// The word `(i, j)` of rows of `pitch` words per lane: from one row's load where every
/// lane reads the same row close by ([`Isa::window_row`]), else gathered.
#[inline(always)]
unsafe fn words_at<S: Isa>(words: *const u32, pitch: i32, i: S::I, j: S::I) -> S::I {
    match S::window_row(words, pitch, i, j) {
        Some(w) => w,
        None => S::gather_u(words, S::add_i(S::mul_small(j, S::splat_i(pitch)), i)),
    }
}

/// The four channels of the f32 texels at element offsets `k4` (texel index times 4):
/// two 64-bit gathers, red-green and blue-alpha.
#[inline(always)]
unsafe fn texel_f32<S: Isa>(p: *const f32, k4: S::I) -> [S::F; 4] {
    let (r, g) = S::gather2(p as *const u32, k4);
    let (b, a) = S::gather2(p.add(2) as *const u32, k4);
    [S::cast_f(r), S::cast_f(g), S::cast_f(b), S::cast_f(a)]
}

/// `(t00 (1 - ax) + t10 ax) (1 - ay) + (t01 (1 - ax) + t11 ax) ay` per channel, in the
/// reference's order.
#[inline(always)]
unsafe fn blend<S: Isa>(t: [[S::F; 4]; 4], ax: S::F, ay: S::F) -> [S::F; 4] {
    let one = S::splat(1.0);
    let (bx, by) = (S::sub(one, ax), S::sub(one, ay));
    let [t00, t10, t01, t11] = t;
    let mut o = [one; 4];
    for c in 0..4 {
        let bottom = S::add(S::mul(t00[c], bx), S::mul(t10[c], ax));
        let top = S::add(S::mul(t01[c], bx), S::mul(t11[c], ax));
        o[c] = S::add(S::mul(bottom, by), S::mul(top, ay));
    }
    o
}

#[inline(always)]
unsafe fn nearest<S: Isa>(l: &LevelPlan, u: S::F, v: S::F) -> [S::F; 4] {
    let x = S::mul(u, S::splat(l.x.size));
    let y = S::mul(v, S::splat(l.y.size));
    let i = wrap_one::<S>(&l.x, S::floor(x));
    let j = wrap_one::<S>(&l.y, S::floor(y));
    fetch::<S>(l, i, j, 4)
}

/// A bilinear lookup's footprint on level `l` at `(u, v)`: the texel-space floors, the
/// blend weights, and the wrapped columns and rows of its four texels.
struct Footprint<S: Isa> {
    fx: S::F,
    fy: S::F,
    ax: S::F,
    ay: S::F,
    i: (S::I, S::I),
    j: (S::I, S::I),
}

#[inline(always)]
unsafe fn footprint<S: Isa>(l: &LevelPlan, u: S::F, v: S::F) -> Footprint<S> {
    let half = S::splat(0.5);
    let x = S::sub(S::mul(u, S::splat(l.x.size)), half);
    let y = S::sub(S::mul(v, S::splat(l.y.size)), half);
    let (fx, fy) = (S::floor(x), S::floor(y));
    Footprint {
        fx,
        fy,
        ax: S::sub(x, fx),
        ay: S::sub(y, fy),
        i: wrap_pair::<S>(&l.x, fx),
        j: wrap_pair::<S>(&l.y, fy),
    }
}

#[inline(always)]
unsafe fn bilinear<S: Isa>(l: &LevelPlan, u: S::F, v: S::F) -> [S::F; 4] {
    let Footprint {
        fx,
        fy,
        ax,
        ay,
        i: (i0, i1),
        j: (j0, j1),
    } = footprint::<S>(l, u, v);
    // Magnified textures: every lane's four texels from two rows of a small window.
    if let Some(t) = S::window_f32(l.f32s, l.x.n, (i0, i1), (j0, j1)) {
        return blend::<S>(t, ax, ay);
    }
    if let Texels::Rgba8 {
        words,
        pitch,
        paired: true,
    } = l.texels
    {
        // The padded words put texel `i + 1` of the wrap right of texel `i` and row
        // `j + 1` a pitch above row `j` (`PackedRgba8`), except that clamp at `f < 0`
        // reads texel 0 twice: selected below, exact (a copy, not arithmetic).
        let [w00, w10, w01, w11] = match S::window(words, pitch, l.y.n, i0, j0) {
            Some(w) => w,
            None => {
                let k0 = S::add_i(S::mul_small(j0, S::splat_i(pitch)), i0);
                let (w00, w10) = S::gather2(words, k0);
                let (w01, w11) = S::gather2(words, S::add_i(k0, S::splat_i(pitch)));
                [w00, w10, w01, w11]
            }
        };
        let zero = S::splat(0.0);
        let left = S::lt(fx, zero);
        let below = S::lt(fy, zero);
        let mut t = [[zero; 4]; 4];
        for c in 0..4 {
            let u = c as u32;
            let (t00, mut t10) = (S::unorm_byte(w00, u), S::unorm_byte(w10, u));
            let (mut t01, mut t11) = (S::unorm_byte(w01, u), S::unorm_byte(w11, u));
            if l.x.wrap == AxisWrap::Clamp {
                t10 = S::sel(left, t00, t10);
                t11 = S::sel(left, t01, t11);
            }
            if l.y.wrap == AxisWrap::Clamp {
                t01 = S::sel(below, t00, t01);
                t11 = S::sel(below, t10, t11);
            }
            t[0][c] = t00;
            t[1][c] = t10;
            t[2][c] = t01;
            t[3][c] = t11;
        }
        return blend::<S>(t, ax, ay);
    }
    let t = [
        fetch::<S>(l, i0, j0, 4),
        fetch::<S>(l, i1, j0, 4),
        fetch::<S>(l, i0, j1, 4),
        fetch::<S>(l, i1, j1, 4),
    ];
    blend::<S>(t, ax, ay)
}

#[inline(always)]
unsafe fn trilinear<S: Isa>(plan: &Plan, u: S::F, v: S::F, lod: S::F, live: usize) -> [S::F; 4] {
    let zero = S::splat(0.0);
    let top = plan.top;
    // NaN reads 0 (`maxps` returns its second operand when one is NaN, as `max` does).
    let lod = S::min(S::max(lod, zero), S::splat(top as f32));
    let l0 = S::floor(lod);
    let t = S::sub(lod, l0);
    let l0i = S::to_i(l0);
    let l1i = S::min_i(S::add_i(l0i, S::splat_i(1)), S::splat_i(top));
    // Lanes past `live` read whatever their LOD picks but never widen the range: the
    // levels are found from masks (a store of the level vectors and a scalar scan of
    // them stalled on the store, 6 % of the kernel).
    let dead = !((1u64 << live) - 1) as u32;
    let (mut a, mut b) = ([zero; 4], [zero; 4]);
    let count = plan.count.min(top as usize + 1) as i32;
    for level in 0..count {
        let at = S::splat_i(level);
        let (ma, mb) = (S::eq_i(l0i, at), S::eq_i(l1i, at));
        if (S::bits(ma) | S::bits(mb)) & !dead == 0 {
            continue;
        }
        let x = mip_bilinear::<S>(plan.level(level as usize), u, v, !dead);
        for c in 0..4 {
            a[c] = S::sel(ma, x[c], a[c]);
            b[c] = S::sel(mb, x[c], b[c]);
        }
    }
    let exact = S::eq(t, zero);
    let bt = S::sub(S::splat(1.0), t);
    let mut o = a;
    for c in 0..4 {
        let mixed = S::add(S::mul(a[c], bt), S::mul(b[c], t));
        o[c] = S::sel(exact, a[c], mixed);
    }
    o
}

/// Lookups of a level that [`mip_bilinear`] read through the plane window (the sweeps
/// check that it ran).
#[cfg(test)]
pub(super) static WINDOWS: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);

/// [`bilinear`] of a trilinear level: from its channel planes without a gather where the
/// copy can and the live lanes' footprints (bits of `live`) fit one window
/// ([`Isa::plane_window`]), the same texels and blend otherwise.
#[inline(always)]
unsafe fn mip_bilinear<S: Isa>(l: &LevelPlan, u: S::F, v: S::F, live: u32) -> [S::F; 4] {
    if l.planes.is_null() {
        return bilinear::<S>(l, u, v);
    }
    let Footprint {
        ax,
        ay,
        i: (i0, i1),
        j: (j0, j1),
        ..
    } = footprint::<S>(l, u, v);
    let t = match S::plane_window(l.planes, l.stride, l.x.n, [i0, i1], [j0, j1], live) {
        Some(t) => {
            #[cfg(test)]
            WINDOWS.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
            t
        }
        None => [
            fetch::<S>(l, i0, j0, 4),
            fetch::<S>(l, i1, j0, 4),
            fetch::<S>(l, i0, j1, 4),
            fetch::<S>(l, i1, j1, 4),
        ],
    };
    blend::<S>(t, ax, ay)
}

/// An environment lookup in direction `(x, y, z)` ([`super::shape::sample`] and
/// [`super::layout`]'s `cube_lookup` / `paraboloid_lookup`, lane by lane). No closures:
/// a closure's body is compiled without the copy's target features, so the intrinsics in
/// it would stay calls.
#[inline(always)]
unsafe fn env<S: Isa>(
    plan: &Plan,
    cube: bool,
    nearest: bool,
    x: S::F,
    y: S::F,
    z: S::F,
) -> [S::F; 4] {
    let (zero, one, half) = (S::splat(0.0), S::splat(1.0), S::splat(0.5));
    // The unit direction, or +z.
    let len = S::sqrt(S::add(S::add(S::mul(x, x), S::mul(y, y)), S::mul(z, z)));
    let ok = S::and_m(S::finite(len), S::gt(len, S::splat(1e-30)));
    let x = S::sel(ok, S::div(x, len), zero);
    let y = S::sel(ok, S::div(y, len), zero);
    let z = S::sel(ok, S::div(z, len), one);
    let (face, s, t) = if cube {
        let (ax, ay, az) = (S::abs(x), S::abs(y), S::abs(z));
        let xm = S::and_m(S::ge(ax, ay), S::ge(ax, az));
        let ym = S::and_m(S::not_m(xm), S::ge(ay, az));
        let (px, py, pz) = (S::ge(x, zero), S::ge(y, zero), S::ge(z, zero));
        let face = pick::<S>(
            xm,
            ym,
            S::sel(px, zero, one),
            S::sel(py, S::splat(2.0), S::splat(3.0)),
            S::sel(pz, S::splat(4.0), S::splat(5.0)),
        );
        let (nx, ny, nz) = (S::neg(x), S::neg(y), S::neg(z));
        let sc = pick::<S>(xm, ym, S::sel(px, nz, z), x, S::sel(pz, x, nx));
        let tc = pick::<S>(xm, ym, ny, S::sel(py, z, nz), ny);
        let m = pick::<S>(xm, ym, ax, ay, az);
        (face, cube_st::<S>(sc, m), cube_st::<S>(tc, m))
    } else {
        let face = S::sel(S::lt(z, zero), one, zero);
        let k = S::div(one, S::add(one, S::abs(z)));
        (face, paraboloid_st::<S>(x, k), paraboloid_st::<S>(y, k))
    };
    let side = plan.side;
    let n = S::splat((side - 2) as f32);
    let base = S::mul_i(S::to_i(face), S::splat_i(side));
    if nearest {
        let (i, j) = (env_inner::<S>(s, n, side), env_inner::<S>(t, n, side));
        return env_fetch::<S>(plan, base, i, j);
    }
    let top = S::add(n, one);
    let xx = S::min(S::max(S::add(S::mul(s, n), half), zero), top);
    let yy = S::min(S::max(S::add(S::mul(t, n), half), zero), top);
    let (fx, fy) = (S::floor(xx), S::floor(yy));
    let (i, j) = (S::to_i(fx), S::to_i(fy));
    let one_i = S::splat_i(1);
    let (i1, j1) = (S::add_i(i, one_i), S::add_i(j, one_i));
    // Neighbouring fragments on one face: the four texels from two rows of the faces
    // (row `face * side + j`, `side` texels to a row) without a gather, as `env_fetch`
    // would read them.
    let edge = S::splat_i(side - 1);
    let cols = (S::min_i(i, edge), S::min_i(i1, edge));
    let rows = (
        S::add_i(base, S::min_i(j, edge)),
        S::add_i(base, S::min_i(j1, edge)),
    );
    let t4 = match S::window_f32(plan.env, side, cols, rows) {
        Some(t) => t,
        None => [
            env_fetch::<S>(plan, base, i, j),
            env_fetch::<S>(plan, base, i1, j),
            env_fetch::<S>(plan, base, i, j1),
            env_fetch::<S>(plan, base, i1, j1),
        ],
    };
    blend::<S>(t4, S::sub(xx, fx), S::sub(yy, fy))
}

/// The x-major value where `xm`, else the y-major one where `ym`, else the z-major one.
#[inline(always)]
unsafe fn pick<S: Isa>(xm: S::M, ym: S::M, xv: S::F, yv: S::F, zv: S::F) -> S::F {
    S::sel(xm, xv, S::sel(ym, yv, zv))
}

/// `((c / m + 1) * 0.5).clamp(0, 1)`.
#[inline(always)]
unsafe fn cube_st<S: Isa>(c: S::F, m: S::F) -> S::F {
    let one = S::splat(1.0);
    let v = S::mul(S::add(S::div(c, m), one), S::splat(0.5));
    S::min(S::max(v, S::splat(0.0)), one)
}

/// `((c * k + 1) * 0.5).clamp(0, 1)`.
#[inline(always)]
unsafe fn paraboloid_st<S: Isa>(c: S::F, k: S::F) -> S::F {
    let one = S::splat(1.0);
    let v = S::mul(S::add(S::mul(c, k), one), S::splat(0.5));
    S::min(S::max(v, S::splat(0.0)), one)
}

/// The nearest bordered texel index of face coordinate `c`: `min(c n, side - 3) + 1`.
#[inline(always)]
unsafe fn env_inner<S: Isa>(c: S::F, n: S::F, side: i32) -> S::I {
    let i = S::min_i(S::to_i(S::mul(c, n)), S::splat_i(side - 3));
    S::add_i(i, S::splat_i(1))
}

/// Texels `(min(i, side - 1), min(j, side - 1))` of the faces at rows `base`.
#[inline(always)]
unsafe fn env_fetch<S: Isa>(plan: &Plan, base: S::I, i: S::I, j: S::I) -> [S::F; 4] {
    let side = S::splat_i(plan.side);
    let edge = S::splat_i(plan.side - 1);
    let row = S::mul_i(S::add_i(base, S::min_i(j, edge)), side);
    let k = S::add_i(row, S::min_i(i, edge));
    let k2 = S::add_i(k, k);
    let k4 = S::add_i(k2, k2);
    texel_f32::<S>(plan.env, k4)
}
