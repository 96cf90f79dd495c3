// texshade: shader `fig2` (tests/shaders/fig2.tsh) as a WGSL fragment shader (entry point `ts_main`).
// Semantics (texshade SPEC section 1, docs/gpu.md): every op's f32 result times 2^shift,
// clamped to [-1, 1]; inputs NaN -> 0, then clamped; min/max/select/compares per
// component as x86; dot3, dot4, lerp and mad in SPEC's order; the output max(x, 0).
// No `precise` in WGSL: the products inside mad, lerp, dot3 and dot4 pass through ts_unfused,
// an exact clamp to bounds they cannot exceed, so that no multiply-add can be fused.
// Interface (GLSL names; WGSL's are the same):
//   sampler2D a (unit 0; WGSL a + a_sampler at bindings 1, 2): texture `a`, sampled values used as they stand
//   sampler2D b (unit 1; WGSL b + b_sampler at bindings 3, 4): texture `b`, sampled values used as they stand
//   sampler2D c (unit 2; WGSL c + c_sampler at bindings 5, 6): texture `c`, sampled values used as they stand
//   sampler2D d (unit 3; WGSL d + d_sampler at bindings 7, 8): texture `d`, sampled values used as they stand
//   in vec4 t0 (location 0): coordinate set 0 (s, t, r, q)
//   in vec4 t1 (location 1): coordinate set 1 (s, t, r, q)
//   uniform vec4 E0 (WGSL TsUniforms at offset 0): light 0's primary colour E0
//   out vec4 ts_frag (location 0): the fragment colour, each component in [0, 1]
struct TsUniforms {
  E0: vec4<f32>,
}
@group(0) @binding(0) var<uniform> ts_u: TsUniforms;
@group(0) @binding(1) var a: texture_2d<f32>;
@group(0) @binding(2) var a_sampler: sampler;
@group(0) @binding(3) var b: texture_2d<f32>;
@group(0) @binding(4) var b_sampler: sampler;
@group(0) @binding(5) var c: texture_2d<f32>;
@group(0) @binding(6) var c_sampler: sampler;
@group(0) @binding(7) var d: texture_2d<f32>;
@group(0) @binding(8) var d_sampler: sampler;
// An access op's value: NaN -> 0 and +-inf -> +-1 by the bits, then clamped to [-1, 1].
fn ts_in(x: vec4<f32>) -> vec4<f32> {
  let bits = bitcast<vec4<u32>>(x);
  let mag = bits & vec4<u32>(0x7fffffffu);
  let inf = select(vec4<f32>(1.0), vec4<f32>(-1.0), bits >= vec4<u32>(0x80000000u));
  let odd = select(inf, vec4<f32>(0.0), mag > vec4<u32>(0x7f800000u));
  return select(clamp(x, vec4<f32>(-1.0), vec4<f32>(1.0)), odd, mag >= vec4<u32>(0x7f800000u));
}
// texshade's sampler coordinates: (s/q, t/q) when q is finite and not 0 or 1, else (s, t);
// a non-finite result reads as 0.
fn ts_uv(c: vec4<f32>) -> vec2<f32> {
  let divide = (bitcast<u32>(c.w) & 0x7fffffffu) < 0x7f800000u && c.w != 0.0 && c.w != 1.0;
  let uv = select(c.xy, c.xy / c.w, divide);
  return select(vec2<f32>(0.0), uv, (bitcast<vec2<u32>>(uv) & vec2<u32>(0x7fffffffu)) < vec2<u32>(0x7f800000u));
}
fn ts_c(x: vec4<f32>) -> vec4<f32> { return clamp(x, vec4<f32>(-1.0), vec4<f32>(1.0)); }
// The fragment colour: x where x > 0, else +0 (by the bits: a compiler may turn a
// select against 0 into max(x, 0), which can keep -0).
fn ts_out(x: vec4<f32>) -> vec4<f32> {
  let keep = select(vec4<u32>(0u), vec4<u32>(0xffffffffu), x > vec4<f32>(0.0));
  return bitcast<vec4<f32>>(bitcast<vec4<u32>>(x) & keep);
}
@fragment
fn ts_main(@location(0) t0: vec4<f32>, @location(1) t1: vec4<f32>) -> @location(0) vec4<f32> {
  // stage `fig2`
  let v0_0 = ts_in(textureSample(a, a_sampler, ts_uv(t0)));
  let v0_1 = ts_in(textureSample(b, b_sampler, ts_uv(t1)));
  let v0_2 = ts_c(v0_0 * v0_1);
  let v0_3 = ts_in(textureSample(c, c_sampler, ts_uv(t0)));
  let v0_4 = vec4<f32>(-0.5);
  let v0_5 = ts_c((v0_3 + v0_4) * 2.0);
  let v0_6 = ts_in(textureSample(d, d_sampler, ts_uv(t1)));
  let v0_7 = ts_c((v0_4 + v0_6) * 2.0);
  let v0_8 = ts_c(v0_5 * v0_7);
  let v0_9 = ts_c(v0_2 + v0_8);
  let v0_10 = ts_in(ts_u.E0);
  let v0_11 = ts_c((v0_9 * v0_10) * 8.0);
  return ts_out(v0_11);
}
