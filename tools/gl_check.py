#!/usr/bin/env python3
"""texshade's GLSL back end checked on a real OpenGL: every corpus shader's
`texshade compile --emit glsl` drawn by Mesa's llvmpipe (or any GL 3.3+ that EGL gives
headless), each pixel compared with `texshade eval --batch` for the same inputs.

Per shader: W x H fragments (default 64 x 64), each its own random inputs:
  - coordinate sets (s, t, r, q): s, t in [-1.5, 2.5] (the wrap is exercised), r in
    [-0.25, 1.25], q exactly 1 for half the fragments, else in [0.5, 2] (the projective
    divide); the vertex colour in [-1.25, 1.25];
  - lights and params: one random value per row of fragments (uniforms: one draw per row),
    in [-1.25, 1.25];
  - textures: 16 x 16 random texels, RGBA32F in [-1.25, 1.25] (the access clamp is
    exercised) with a few NaN, +-inf and -0 texels (and with --subnormals a few
    subnormal ones), NEAREST (or --filter bilinear),
    REPEAT; depth textures DEPTH_COMPONENT32F in [0, 1], NEAREST, compare mode set from
    the interface (`--emit json`'s "interface").
The GL side draws one point per pixel (a point's varyings are its vertex's values, so the
fragment's inputs are exactly the random ones; a quad would interpolate them) into an
RGBA32F framebuffer; texshade samples the same texels with its own sampler. The colours
are compared bit for bit.

usage: gl_check.py [--texshade PATH] [--size N] [--seed S] [--filter nearest|bilinear]
                   [--no-special] [--subnormals] [--strip-precise] [--markdown]
                   [SHADER.tsh ...]
needs: python3 with moderngl and numpy; Mesa's EGL (Debian: libgl1-mesa-dri libegl-mesa0
libegl1). Exit status 0 when every compared shader agrees bit for bit (with --filter
nearest), 1 otherwise, 2 when no GL context can be made.
"""
import argparse, atexit, ctypes, glob, json, os, shutil, subprocess, sys, tempfile
import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)

GL_TEXTURE_2D = 0x0DE1
GL_DEPTH_COMPONENT32F = 0x8CAC
GL_DEPTH_COMPONENT = 0x1902
GL_FLOAT = 0x1406
COMPARE = {'GL_LESS': '<', 'GL_LEQUAL': '<=', 'GL_GREATER': '>', 'GL_GEQUAL': '>=',
           'GL_EQUAL': '==', 'GL_NOTEQUAL': '!='}


def corpus():
    """(name, path) of every corpus shader file, and the scenes' inline shaders."""
    files = sorted(glob.glob(os.path.join(ROOT, 'tests/shaders/*.tsh')))
    files += sorted(glob.glob(os.path.join(ROOT, 'examples/**/*.tsh'), recursive=True))
    # Every op once, each feeding the next (the corpus leaves some out).
    files.append(os.path.join(HERE, 'gl_check_ops.tsh'))
    out = [(os.path.relpath(f, ROOT), f) for f in files]
    try:
        import tomllib
    except ImportError:
        return out
    tmp = tempfile.mkdtemp(prefix='gl_check_')
    atexit.register(shutil.rmtree, tmp, ignore_errors=True)
    for scene in sorted(glob.glob(os.path.join(ROOT, 'examples/scenes/*.toml'))):
        with open(scene, 'rb') as f:
            doc = tomllib.load(f)
        for name, m in sorted(doc.get('materials', {}).items()):
            if 'source' in m:
                p = os.path.join(tmp, f'{os.path.basename(scene)}.{name}.tsh')
                with open(p, 'w') as f:
                    f.write(m['source'])
                out.append((f'{os.path.relpath(scene, ROOT)} [{name}]', p))
    return out


def run(cmd, **kw):
    return subprocess.run(cmd, capture_output=True, text=True, **kw)


def bits(a):
    return np.ascontiguousarray(a, dtype='<f4').view('<u4').ravel().tolist()


def random_inputs(rng, iface, w, h, special, subnormals):
    n = w * h
    sets = {}
    for c in iface['coord_sets']:
        v = np.empty((n, 4), dtype='f4')
        v[:, 0:2] = rng.uniform(-1.5, 2.5, (n, 2))
        v[:, 2] = rng.uniform(-0.25, 1.25, n)
        v[:, 3] = np.where(rng.random(n) < 0.5, 1.0, rng.uniform(0.5, 2.0, n))
        sets[c['set']] = v
    color = rng.uniform(-1.25, 1.25, (n, 4)).astype('f4') if iface['color'] else None
    uniforms = {u['name']: rng.uniform(-1.25, 1.25, (h, 4)).astype('f4') for u in iface['uniforms']}
    textures = {}
    for t in iface['textures']:
        if t['format'] == 'depth':
            d = rng.uniform(0.0, 1.0, (16, 16)).astype('f4')
            textures[t['name']] = d
        else:
            v = rng.uniform(-1.25, 1.25, (16, 16, 4)).astype('f4')
            if t['format'] == 'signed' or t['format'] == 'stencil':
                v = rng.integers(0, 256, (16, 16, 4)).astype('f4') / np.float32(255)
            if special:
                flat = v.reshape(-1)
                picks = rng.choice(flat.size, 8, replace=False)
                flat[picks] = np.array([np.nan, np.inf, -np.inf, -0.0, np.nan, 1.0, -np.inf, 0.0],
                                       dtype='f4')
            if subnormals:
                flat = v.reshape(-1)
                picks = rng.choice(flat.size, 8, replace=False)
                flat[picks] = np.float32(1e-40) * rng.uniform(-1, 1, 8).astype('f4')
            textures[t['name']] = v
    return sets, color, uniforms, textures


def batch_file(iface, w, h, sets, color, uniforms, textures, filt):
    n = w * h
    lights, params = {}, {}
    for u in iface['uniforms']:
        per_frag = np.repeat(uniforms[u['name']], w, axis=0)  # row y -> fragments y*w..
        holds = u['holds']
        if 'light' in holds:
            lights[str(holds['light'])] = bits(per_frag)
        else:
            params[holds['param']] = bits(per_frag)
    tex = {}
    for t in iface['textures']:
        v = textures[t['name']]
        if t['format'] == 'depth':
            texels = np.zeros((16, 16, 4), dtype='f4')
            texels[..., 0] = v
            texels[..., 3] = 1.0
            tex[t['name']] = dict(width=16, height=16, texels=bits(texels), filter='nearest',
                                  wrap='repeat', format='depth')
        else:
            # texshade samples what the GL shader computes after the documented conversion.
            if t['format'] == 'signed':
                v = v * np.float32(2) - np.float32(1)
            elif t['format'] == 'stencil':
                s = v[..., 0].copy()
                v = np.ones_like(v)
                v[..., 3] = s
            tex[t['name']] = dict(width=16, height=16, texels=bits(v), filter=filt,
                                  wrap='repeat', format='float')
    out = dict(fragments=n, coord_sets={str(k): bits(v) for k, v in sets.items()},
               lights=lights, params=params, textures=tex)
    if color is not None:
        out['color'] = bits(color)
    return out


VERTEX = '''#version {version} core
in vec2 ts_pos;
{ins}
void main() {{
  gl_Position = vec4(ts_pos, 0.0, 1.0);
  gl_PointSize = 1.0;
{copies}
}}
'''


def draw(ctx, gl, glsl, version, iface, w, h, sets, color, uniforms, textures, filt):
    import moderngl
    names = [c['name'] for c in iface['coord_sets']] + (['color'] if iface['color'] else [])
    vs = VERTEX.format(
        version=version,
        ins='\n'.join(f'in vec4 a_{n};\nout vec4 {n};' for n in names),
        copies='\n'.join(f'  {n} = a_{n};' for n in names))
    prog = ctx.program(vertex_shader=vs, fragment_shader=glsl)
    n = w * h
    ys, xs = np.divmod(np.arange(n), w)
    pos = np.stack([(2 * xs + 1) / w - 1, (2 * ys + 1) / h - 1], axis=1).astype('f4')
    cols = [pos]
    fmt = ['2f']
    attrs = ['ts_pos']
    for c in iface['coord_sets']:
        cols.append(sets[c['set']])
        fmt.append('4f')
        attrs.append('a_' + c['name'])
    if iface['color']:
        cols.append(color)
        fmt.append('4f')
        attrs.append('a_color')
    # Attributes the linker dropped (unused) are left out of the buffer layout.
    keep = [i for i, a in enumerate(attrs) if a in prog]
    data = np.concatenate([cols[i] for i in keep], axis=1).astype('f4')
    vbo = ctx.buffer(data.tobytes())
    vao = ctx.vertex_array(prog, [(vbo, ' '.join(fmt[i] for i in keep), *[attrs[i] for i in keep])])
    objs = []
    for unit, t in enumerate(iface['textures']):
        v = textures[t['name']]
        if t['format'] == 'depth':
            tex = ctx.depth_texture((16, 16), v.tobytes())
            tex.use(unit)
            # moderngl makes DEPTH_COMPONENT24; re-specify as 32F, the f32 depths exactly.
            gl.glTexImage2D(GL_TEXTURE_2D, 0, GL_DEPTH_COMPONENT32F, 16, 16, 0,
                            GL_DEPTH_COMPONENT, GL_FLOAT, v.ctypes.data_as(ctypes.c_void_p))
            tex.filter = (moderngl.NEAREST, moderngl.NEAREST)
            tex.compare_func = COMPARE[t['compare']['gl']]
        else:
            tex = ctx.texture((16, 16), 4, v.astype('f4').tobytes(), dtype='f4')
            f = moderngl.NEAREST if filt == 'nearest' else moderngl.LINEAR
            tex.filter = (f, f)
        tex.repeat_x = tex.repeat_y = True
        tex.use(unit)
        objs.append(tex)
        if t['sampler'] in prog:
            prog[t['sampler']] = unit
    fbo = ctx.framebuffer(color_attachments=[ctx.texture((w, h), 4, dtype='f4')])
    fbo.use()
    fbo.clear(0.0, 0.0, 0.0, 0.0)
    for y in range(h):
        for name, vals in uniforms.items():
            if name in prog:
                prog[name].value = tuple(float(x) for x in vals[y])
        vao.render(moderngl.POINTS, vertices=w, first=y * w)
    ctx.finish()
    out = np.frombuffer(fbo.read(components=4, dtype='f4'), dtype='<f4').reshape(n, 4).copy()
    for o in objs + [fbo, vao, vbo, prog]:
        o.release()
    return out


def check(ctx, gl, texshade, name, path, args, rng):
    comp = run([texshade, 'compile', path, '--emit', 'json'])
    if comp.returncode != 0:
        return dict(name=name, status='compile failed: ' + comp.stderr.strip().splitlines()[0])
    iface = json.loads(comp.stdout)['interface']
    if 'error' in iface:
        return dict(name=name, status='refused: ' + iface['error'])
    glsl = run([texshade, 'compile', path, '--emit', 'glsl'])
    if glsl.returncode != 0:
        return dict(name=name, status='refused: ' + glsl.stderr.strip())
    text = glsl.stdout.replace('precise vec4', 'vec4') if args.strip_precise else glsl.stdout
    w = h = args.size
    sets, color, uniforms, textures = random_inputs(rng, iface, w, h, not args.no_special,
                                                  args.subnormals)
    batch = batch_file(iface, w, h, sets, color, uniforms, textures, args.filter)
    with tempfile.NamedTemporaryFile('w', suffix='.json', delete=False) as f:
        json.dump(batch, f)
        bpath = f.name
    ev = run([texshade, 'eval', path, '--batch', bpath])
    os.unlink(bpath)
    if ev.returncode != 0:
        return dict(name=name, status='eval failed: ' + ev.stderr.strip())
    want = np.array(json.loads(ev.stdout)['rgba_bits'], dtype='<u4').view('<f4').reshape(-1, 4)
    try:
        got = draw(ctx, gl, text, iface['glsl_version'], iface, w, h, sets, color,
                   uniforms, textures, args.filter)
    except Exception as e:  # a GL compile or link error: the shader's own fault
        return dict(name=name, status=f'GL error: {e}')
    differ = np.any(got.view('<u4') != want.view('<u4'), axis=1)
    diff = np.abs(got.astype('f8') - want.astype('f8'))
    diff[np.isnan(diff)] = np.inf
    return dict(name=name, status='ok', pixels=int(w * h), differ=int(differ.sum()),
                max_diff=float(diff.max()), version=iface['glsl_version'])


def main():
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('shaders', nargs='*', help='shader files (default: the corpus)')
    ap.add_argument('--texshade', default=os.path.join(ROOT, 'target/debug/texshade'))
    ap.add_argument('--size', type=int, default=64)
    ap.add_argument('--seed', type=int, default=17)
    ap.add_argument('--filter', choices=['nearest', 'bilinear'], default='nearest')
    ap.add_argument('--no-special', action='store_true', help='no NaN, inf and -0 texels')
    ap.add_argument('--subnormals', action='store_true',
                    help='a few subnormal texels (GLs may flush them to zero; llvmpipe does)')
    ap.add_argument('--strip-precise', action='store_true',
                    help='an experiment: draw the GLSL with its `precise` qualifiers removed')
    ap.add_argument('--markdown', action='store_true', help='print the table as Markdown')
    args = ap.parse_args()
    try:
        import moderngl
        ctx = moderngl.create_standalone_context(backend='egl', require=330)
        gl = ctypes.CDLL('libOpenGL.so.0')
    except Exception as e:
        print(f'gl_check: no OpenGL context ({e}); nothing compared', file=sys.stderr)
        return 2
    shaders = [(p, p) for p in args.shaders] if args.shaders else corpus()
    rng = np.random.default_rng(args.seed)
    rows = [check(ctx, gl, args.texshade, name, path, args, rng) for name, path in shaders]
    renderer = ctx.info['GL_RENDERER']
    print(f'{renderer}, {ctx.info["GL_VERSION"]}; {args.size}x{args.size} fragments per shader, '
          f'{args.filter} textures, seed {args.seed}')
    bad = 0
    if args.markdown:
        print('\n| shader | GLSL | pixels compared | pixels different | max difference |')
        print('| --- | --- | --- | --- | --- |')
    for r in rows:
        if r['status'] != 'ok':
            bad += 1
            line = (f"| {r['name']} | | | | {r['status']} |" if args.markdown
                    else f"{r['name']:<48} {r['status']}")
        else:
            bad += (r['differ'] > 0 and args.filter == 'nearest' and not args.subnormals
                    and not args.strip_precise)
            line = (f"| {r['name']} | {r['version']} | {r['pixels']} | {r['differ']} | {r['max_diff']:.3g} |"
                    if args.markdown else
                    f"{r['name']:<48} {r['version']}  {r['pixels']:>6} compared  {r['differ']:>6} different  max {r['max_diff']:.3g}")
        print(line)
    return 1 if bad else 0


if __name__ == '__main__':
    sys.exit(main())
