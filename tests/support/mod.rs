//! Shared by the engine property tests: a generator of random valid stack programs and
//! procedural inputs that differ per fragment, usable by the naive interpreter (one
//! fragment at a time) and by the batched engines (a batch of lanes at a time).

#![allow(dead_code)]

use std::ops::Range;

use proptest::prelude::*;
use texshade::compiler::front::builder::{ProgramBuilder, ShaderBuilder};
use texshade::vm::exec::{BatchInputs, Coords, Lane, Lanes4};
use texshade::vm::{FragmentInputs, Instr, Op, ParamId, Program, TexId};

// ---------------------------------------------------------------- procedural inputs

/// Inputs that vary per fragment: coordinate sets, lights and the vertex colour drift with
/// the fragment index, and textures depend on the coordinates they are sampled at (so a
/// dependent lookup really depends on the earlier stage).
#[derive(Clone, Debug)]
pub struct ProcInputs {
    pub textures: Vec<[f32; 4]>,
    pub coord_sets: Vec<[f32; 4]>,
    pub lights: Vec<[f32; 4]>,
    pub color: [f32; 4],
    pub params: Vec<[f32; 4]>,
}

fn pick(v: &[[f32; 4]], i: usize) -> [f32; 4] {
    if v.is_empty() {
        [0.0; 4]
    } else {
        v[i % v.len()]
    }
}

/// A small per-fragment, per-component offset in [-0.6, 0.6].
fn wobble(frag: usize, salt: usize) -> f32 {
    let h = (frag.wrapping_mul(2_654_435_761) ^ salt.wrapping_mul(40_503)) % 97;
    h as f32 / 80.0 - 0.6
}

impl ProcInputs {
    pub fn at(&self, frag: usize) -> Fragment<'_> {
        Fragment { inputs: self, frag }
    }

    fn texel(&self, tex: u16, c: [f32; 4]) -> [f32; 4] {
        let b = pick(&self.textures, tex as usize);
        [b[0] + c[0], b[1] * c[1], b[2] - c[2], b[3] + c[3] * 0.5]
    }

    fn coords(&self, set: u32, frag: usize) -> [f32; 4] {
        let b = pick(&self.coord_sets, set as usize);
        let s = set as usize * 4;
        [0, 1, 2, 3].map(|j| b[j] + wobble(frag, s + j))
    }

    fn lit(&self, light: u32, frag: usize) -> [f32; 4] {
        let b = pick(&self.lights, light as usize);
        let s = 100 + light as usize * 4;
        [0, 1, 2, 3].map(|j| b[j] * (1.0 + wobble(frag, s + j)))
    }

    fn col(&self, frag: usize) -> [f32; 4] {
        [0, 1, 2, 3].map(|j| self.color[j] - wobble(frag, 200 + j))
    }
}

/// One fragment's view, for the interpreter.
pub struct Fragment<'a> {
    inputs: &'a ProcInputs,
    frag: usize,
}

impl FragmentInputs for Fragment<'_> {
    fn sample(&self, tex: TexId, coord: [f32; 4]) -> [f32; 4] {
        self.inputs.texel(tex.0, coord)
    }
    fn coord_set(&self, set: u32) -> [f32; 4] {
        self.inputs.coords(set, self.frag)
    }
    fn light(&self, light: u32) -> [f32; 4] {
        self.inputs.lit(light, self.frag)
    }
    fn color(&self) -> [f32; 4] {
        self.inputs.col(self.frag)
    }
    fn param(&self, param: ParamId) -> [f32; 4] {
        pick(&self.inputs.params, param.0 as usize)
    }
}

fn per_lane(frags: Range<usize>, out: &mut Lanes4, f: impl Fn(usize, usize) -> [f32; 4]) {
    for (lane, frag) in frags.enumerate() {
        let v = f(lane, frag);
        for c in 0..4 {
            out[c][lane] = v[c];
        }
    }
}

fn lane_coord(coords: Coords<'_>, lane: usize) -> [f32; 4] {
    [0, 1, 2, 3].map(|c| coords[c][lane])
}

impl BatchInputs for ProcInputs {
    fn coord_set(&self, set: u32, frags: Range<usize>, out: &mut Lanes4) {
        per_lane(frags, out, |_, f| self.coords(set, f));
    }
    fn sample(&self, tex: u16, coords: Coords<'_>, frags: Range<usize>, out: &mut Lanes4) {
        per_lane(frags, out, |l, _| self.texel(tex, lane_coord(coords, l)));
    }
    fn sample_depth(&self, tex: u16, coords: Coords<'_>, frags: Range<usize>, out: &mut Lane) {
        for (lane, _) in frags.enumerate() {
            out[lane] = self.texel(tex, lane_coord(coords, lane))[0];
        }
    }
    fn light(&self, light: u32, frags: Range<usize>, out: &mut Lanes4) {
        per_lane(frags, out, |_, f| self.lit(light, f));
    }
    fn color(&self, frags: Range<usize>, out: &mut Lanes4) {
        per_lane(frags, out, |_, f| self.col(f));
    }
    fn param(&self, param: u16) -> [f32; 4] {
        pick(&self.params, param as usize)
    }
}

/// Component values, some outside [-1, 1], infinite or NaN.
pub fn input_value() -> impl Strategy<Value = f32> + Clone {
    prop_oneof![
        8 => -1.5f32..1.5,
        1 => Just(0.0f32),
        1 => Just(-0.0f32),
        1 => Just(1.0f32),
        1 => Just(-1.0f32),
        1 => Just(f32::INFINITY),
        1 => Just(f32::NEG_INFINITY),
        1 => Just(f32::NAN),
        1 => Just(1e30f32),
    ]
}

pub fn vec4(s: impl Strategy<Value = f32> + Clone) -> impl Strategy<Value = [f32; 4]> {
    [s.clone(), s.clone(), s.clone(), s]
}

pub fn inputs() -> impl Strategy<Value = ProcInputs> {
    (
        proptest::collection::vec(vec4(input_value()), 4),
        proptest::collection::vec(vec4(input_value()), 3),
        proptest::collection::vec(vec4(input_value()), 2),
        vec4(input_value()),
        proptest::collection::vec(vec4(input_value()), 2),
    )
        .prop_map(|(textures, coord_sets, lights, color, params)| ProcInputs {
            textures,
            coord_sets,
            lights,
            color,
            params,
        })
}

// ---------------------------------------------------------------- random programs

#[derive(Clone, Debug)]
pub enum Step {
    Texture(u8, u8),
    TexCoord(u8),
    Lighting(u8),
    Color,
    Param(u8),
    Constant([f32; 4], u8),
    Dup,
    Pop,
    Swap,
    Pick(u8),
    Roll(u8),
    Op(Op),
    Shift(i32),
    Swizzle([u8; 4]),
    Mask(u8),
    /// Push two depths (from `depth K` or the depth texture) and compare them.
    DepthCmp(Op, Option<u8>, Option<u8>),
}

fn constant_value() -> impl Strategy<Value = f32> + Clone {
    prop_oneof![
        3 => -2.0f32..2.0,
        1 => Just(0.0f32),
        1 => Just(-0.0f32),
        1 => Just(1.0f32),
        1 => Just(-1.0f32),
        1 => Just(0.5f32),
        1 => Just(-0.5f32),
        1 => Just(3.0f32),
    ]
}

/// Every op, or (for lowp) only the continuous ones: no comparison, no select, no depth.
pub fn step(decisions: bool) -> BoxedStrategy<Step> {
    let ops: Vec<Op> = Op::ALL
        .into_iter()
        .filter(|op| decisions || !matches!(op, Op::Cmp(_) | Op::Select))
        .collect();
    let cmps: Vec<Op> = Op::ALL
        .into_iter()
        .filter(|op| matches!(op, Op::Cmp(_)))
        .collect();
    let common = prop_oneof![
        3 => (0u8..3, 0u8..3).prop_map(|(t, k)| Step::Texture(t, k)),
        1 => (0u8..3).prop_map(Step::TexCoord),
        1 => (0u8..2).prop_map(Step::Lighting),
        1 => Just(Step::Color),
        1 => (0u8..2).prop_map(Step::Param),
        2 => (vec4(constant_value()), prop_oneof![Just(1u8), Just(3u8), Just(4u8)])
            .prop_map(|(v, a)| Step::Constant(v, a)),
        1 => Just(Step::Dup),
        1 => Just(Step::Pop),
        1 => Just(Step::Swap),
        1 => (0u8..4).prop_map(Step::Pick),
        1 => (0u8..4).prop_map(Step::Roll),
        8 => proptest::sample::select(ops).prop_map(Step::Op),
        2 => prop_oneof![Just(0), Just(0), -8i32..=8].prop_map(Step::Shift),
        1 => [0u8..4, 0u8..4, 0u8..4, 0u8..4].prop_map(Step::Swizzle),
        1 => (1u8..16).prop_map(Step::Mask),
    ];
    if decisions {
        let depth = (
            proptest::sample::select(cmps),
            proptest::option::of(0u8..3),
            proptest::option::of(0u8..3),
        )
            .prop_map(|(c, a, b)| Step::DepthCmp(c, a, b));
        prop_oneof![20 => common, 1 => depth].boxed()
    } else {
        common.boxed()
    }
}

pub fn steps(decisions: bool, max: usize) -> impl Strategy<Value = Vec<Step>> {
    proptest::collection::vec(step(decisions), 1..max)
}

const LETTERS: [char; 4] = ['r', 'g', 'b', 'a'];

/// Emit `steps` into `s`, skipping those the current stack depth does not allow, and
/// make sure the stage leaves a result.
pub fn emit(s: &mut ShaderBuilder<'_>, steps: &[Step]) {
    let mut depth = 0usize;
    const MAX: usize = 16;
    for st in steps {
        let (needs, pushes) = match st {
            Step::Dup => (1, 2),
            Step::Pop => (1, 0),
            Step::Swap => (2, 2),
            Step::Pick(n) => (*n as usize + 1, *n as usize + 2),
            Step::Roll(n) => (*n as usize + 1, *n as usize + 1),
            Step::Op(op) => (op.arity(), 1),
            Step::Shift(_) => (0, 0),
            Step::Swizzle(_) => (1, 1),
            Step::Mask(_) => (2, 1),
            Step::DepthCmp(..) => (0, 2),
            _ => (0, 1),
        };
        if depth < needs || depth - needs + pushes > MAX {
            continue;
        }
        match st {
            Step::Texture(t, k) => {
                s.texture(["a", "b", "c"][*t as usize], *k as u32);
            }
            Step::TexCoord(k) => {
                s.texcoord(*k as u32);
            }
            Step::Lighting(l) => {
                s.lighting(*l as u32);
            }
            Step::Color => {
                s.color();
            }
            Step::Param(p) => {
                s.param(["p", "q"][*p as usize]);
            }
            Step::Constant(v, a) => {
                match a {
                    1 => s.constant1(v[0]),
                    3 => s.constant3(v[0], v[1], v[2]),
                    _ => s.constant4(v[0], v[1], v[2], v[3]),
                };
            }
            Step::Dup => {
                s.dup();
            }
            Step::Pop => {
                s.pop();
            }
            Step::Swap => {
                s.swap();
            }
            Step::Pick(n) => {
                s.pick(*n);
            }
            Step::Roll(n) => {
                s.roll(*n);
            }
            Step::Op(op) => {
                s.push(Instr::Op(*op));
            }
            Step::Shift(n) => {
                s.shift(*n);
            }
            Step::Swizzle(p) => {
                let p: String = p.iter().map(|&i| LETTERS[i as usize]).collect();
                s.swizzle(&p);
            }
            Step::Mask(m) => {
                let p: String = (0..4)
                    .filter(|i| m & (1 << i) != 0)
                    .map(|i| LETTERS[i])
                    .collect();
                s.mask(&p);
            }
            Step::DepthCmp(c, a, b) => {
                for d in [a, b] {
                    match d {
                        Some(k) => s.depth(*k as u32),
                        None => s.texture("z", 1),
                    };
                }
                s.push(Instr::Op(*c));
                depth += 1;
                continue;
            }
        }
        depth = depth - needs + pushes;
    }
    if depth == 0 {
        s.texture("a", 0);
    }
}

/// One stage of `steps`.
pub fn one_stage(steps: &[Step]) -> Program {
    let mut b = ProgramBuilder::new();
    b.depth_texture("z");
    emit(&mut b.shader("random"), steps);
    b.finish().expect("generated programs are valid")
}

/// Stage A feeding coordinate set `set` of stage B through `texgen A set 1`.
pub fn two_stages(a: &[Step], b: &[Step], set: u32) -> Program {
    let mut pb = ProgramBuilder::new();
    pb.depth_texture("z");
    emit(&mut pb.shader("A"), a);
    pb.texgen("A", set, 1);
    emit(&mut pb.shader("B"), b);
    pb.finish().expect("generated programs are valid")
}

/// The shader corpus `tests/shaders/*.{tsh,paper}` (not the golden schedules beside
/// them), by file name, in name order.
pub fn corpus() -> Vec<(String, Program)> {
    use texshade::compiler::front;
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/shaders");
    let mut entries: Vec<_> = std::fs::read_dir(&dir)
        .expect("the corpus directory")
        .flatten()
        .filter(|e| {
            let path = e.path();
            matches!(
                path.extension().and_then(|x| x.to_str()),
                Some("tsh" | "paper")
            )
        })
        .collect();
    entries.sort_by_key(|e| e.path());
    entries
        .into_iter()
        .map(|e| {
            let path = e.path();
            let src = std::fs::read_to_string(&path).expect("a readable shader");
            let (program, _) = front::parse(&src, &texshade::vm::Limits::default())
                .unwrap_or_else(|d| panic!("{}: {}", path.display(), d[0].message));
            let name = path.file_name().map(|n| n.to_string_lossy().into_owned());
            (name.unwrap_or_default(), program)
        })
        .collect()
}

// ---------------------------------------------------------------- constant inputs

/// A small deterministic generator (xorshift) for tests that want reproducible values
/// without proptest's machinery: values in [-1.5, 1.5), some outside the clamp range.
pub struct Rng(pub u64);

impl Rng {
    pub fn next(&mut self) -> f32 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        ((self.0 >> 40) as f32 / (1u64 << 24) as f32) * 3.0 - 1.5
    }

    pub fn vec4(&mut self) -> [f32; 4] {
        [self.next(), self.next(), self.next(), self.next()]
    }
}

/// Inputs that are the same for every fragment, drawn from `rng`: one value per texture,
/// coordinate set (16), light (8), param and the vertex colour.
pub fn constant_inputs(program: &Program, rng: &mut Rng) -> texshade::vm::ConstantInputs {
    texshade::vm::ConstantInputs {
        textures: (0..program.textures.len()).map(|_| rng.vec4()).collect(),
        coord_sets: (0..16).map(|_| rng.vec4()).collect(),
        lights: (0..8).map(|_| rng.vec4()).collect(),
        color: rng.vec4(),
        params: (0..program.params.len()).map(|_| rng.vec4()).collect(),
    }
}

/// The compiled `bytecode` on the batched VM (three lanes, on every copy of the batch
/// loop the CPU runs) against the naive interpreter on `program`, bit for bit, over
/// `runs` draws of constant inputs from `rng`; `label` names the shader in a failure.
pub fn assert_vm_matches_naive(
    label: &str,
    program: &Program,
    bytecode: &texshade::vm::bytecode::Bytecode,
    rng: &mut Rng,
    runs: usize,
) {
    use texshade::vm::exec::{Isa, Vm};
    // Every copy of the batch loop this CPU runs (portable, AVX2, AVX-512), on every
    // copy of an unrolled kernel (modulo variable expansion: each copy is a whole
    // program for one fragment).
    let vms: Vec<Vm> = (0..bytecode.unroll())
        .flat_map(|j| {
            let vm = Vm::new(&bytecode.copy(j));
            Isa::ALL
                .into_iter()
                .filter(|i| i.available())
                .map(move |i| Vm::with_isa(vm.loaded().clone(), i))
        })
        .collect();
    for _ in 0..runs {
        let inputs = constant_inputs(program, rng);
        let want = texshade::vm::run(program, &inputs).unwrap();
        for vm in &vms {
            let mut out = [[0.0f32; 4]; 3];
            vm.run(&inputs, 0..3, &mut out).unwrap();
            for px in out {
                assert_eq!(
                    px.map(f32::to_bits),
                    want.to_bits(),
                    "{label} {:?}: vm {px:?} naive {:?}",
                    vm.isa(),
                    want.0
                );
            }
        }
    }
}
