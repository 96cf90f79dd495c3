// texshade: shader `fig2` (tests/shaders/fig2.tsh) as an OpenGL fragment shader (GLSL 3.30 core).
// Semantics (texshade SPEC section 1, docs/gpu.md): every op's f32 result times 2^shift,
// clamped to [-1, 1]; inputs NaN -> 0, then clamped; min/max/select/compares per
// component as x86; dot3, dot4, lerp and mad in SPEC's order; the output max(x, 0).
// Interface:
//   sampler2D a (unit 0; WGSL a + a_sampler at bindings 1, 2): texture `a`, sampled values used as they stand
//   sampler2D b (unit 1; WGSL b + b_sampler at bindings 3, 4): texture `b`, sampled values used as they stand
//   sampler2D c (unit 2; WGSL c + c_sampler at bindings 5, 6): texture `c`, sampled values used as they stand
//   sampler2D d (unit 3; WGSL d + d_sampler at bindings 7, 8): texture `d`, sampled values used as they stand
//   in vec4 t0 (location 0): coordinate set 0 (s, t, r, q)
//   in vec4 t1 (location 1): coordinate set 1 (s, t, r, q)
//   uniform vec4 E0 (WGSL TsUniforms at offset 0): light 0's primary colour E0
//   out vec4 ts_frag (location 0): the fragment colour, each component in [0, 1]
#version 330 core
uniform sampler2D a;
uniform sampler2D b;
uniform sampler2D c;
uniform sampler2D d;
in vec4 t0;
in vec4 t1;
uniform vec4 E0;
layout(location = 0) out vec4 ts_frag;
vec4 ts_tex_a(vec2 ts_st) { return texture(a, ts_st); }
vec4 ts_tex_b(vec2 ts_st) { return texture(b, ts_st); }
vec4 ts_tex_c(vec2 ts_st) { return texture(c, ts_st); }
vec4 ts_tex_d(vec2 ts_st) { return texture(d, ts_st); }
// ---- texshade body: the same in every GLSL dialect ----
// An access op's value: NaN -> 0 and +-inf -> +-1 by the bits, then clamped to [-1, 1].
vec4 ts_in(vec4 x) {
  uvec4 bits = floatBitsToUint(x);
  uvec4 mag = bits & uvec4(0x7fffffffu);
  vec4 inf = mix(vec4(1.0), vec4(-1.0), greaterThanEqual(bits, uvec4(0x80000000u)));
  vec4 odd = mix(inf, vec4(0.0), greaterThan(mag, uvec4(0x7f800000u)));
  return mix(clamp(x, -1.0, 1.0), odd, greaterThanEqual(mag, uvec4(0x7f800000u)));
}
// texshade's sampler coordinates: (s/q, t/q) when q is finite and not 0 or 1, else (s, t);
// a non-finite result reads as 0.
vec2 ts_uv(vec4 c) {
  bool divide = (floatBitsToUint(c.w) & 0x7fffffffu) < 0x7f800000u && c.w != 0.0 && c.w != 1.0;
  vec2 uv = divide ? c.xy / c.w : c.xy;
  return mix(vec2(0.0), uv, lessThan(floatBitsToUint(uv) & uvec2(0x7fffffffu), uvec2(0x7f800000u)));
}
// The fragment colour: x where x > 0, else +0 (by the bits: a compiler may turn a
// select against 0 into max(x, 0), which can keep -0).
vec4 ts_out(vec4 x) {
  uvec4 keep = uvec4(greaterThan(x, vec4(0.0))) * 0xffffffffu;
  return uintBitsToFloat(floatBitsToUint(x) & keep);
}
void main() {
  // stage `fig2`
  vec4 v0_0 = ts_in(ts_tex_a(ts_uv(t0)));
  vec4 v0_1 = ts_in(ts_tex_b(ts_uv(t1)));
  vec4 v0_2 = clamp(v0_0 * v0_1, -1.0, 1.0);
  vec4 v0_3 = ts_in(ts_tex_c(ts_uv(t0)));
  vec4 v0_4 = vec4(-0.5);
  vec4 v0_5 = clamp((v0_3 + v0_4) * 2.0, -1.0, 1.0);
  vec4 v0_6 = ts_in(ts_tex_d(ts_uv(t1)));
  vec4 v0_7 = clamp((v0_4 + v0_6) * 2.0, -1.0, 1.0);
  vec4 v0_8 = clamp(v0_5 * v0_7, -1.0, 1.0);
  vec4 v0_9 = clamp(v0_2 + v0_8, -1.0, 1.0);
  vec4 v0_10 = ts_in(E0);
  vec4 v0_11 = clamp((v0_9 * v0_10) * 8.0, -1.0, 1.0);
  ts_frag = ts_out(v0_11);
}
