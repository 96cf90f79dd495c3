#!/usr/bin/env python3
"""Writes the texture files of examples/scenes/texture-files.toml (deterministic):

  sky-cross.png    128 x 96 RGBA8: a cube map of 32 x 32 faces as a horizontal cross
                   (+y on top; -x, +z, +x, -z across the middle; -y below), a sky
                   gradient by direction with a grid of lines every 22.5 degrees
  occluder16.png   64 x 64 grey, 16 bits: depth = value / 65535, a slope with three discs
  occluder.pfm     64 x 64 `Pf` little-endian floats, bottom row first: a ring

Run from anywhere: python3 examples/textures/make_texture_files.py
"""
import os
import struct

import numpy as np
from PIL import Image

HERE = os.path.dirname(os.path.abspath(__file__))
N = 32

# (column, row) of each face's tile in the cross, row 0 at the top; OpenGL's face order.
TILES = [(2, 1), (0, 1), (1, 0), (1, 2), (1, 1), (3, 1)]


def direction(face, s, t):
    """texshade's cube_direction: the direction at face point (s, t)."""
    sc, tc = 2 * s - 1, 2 * t - 1
    one = np.ones_like(sc)
    d = [
        (one, -tc, -sc),
        (-one, -tc, sc),
        (sc, one, tc),
        (sc, -one, -tc),
        (sc, -tc, one),
        (-sc, -tc, -one),
    ][face]
    d = np.stack(d, axis=-1)
    return d / np.linalg.norm(d, axis=-1, keepdims=True)


def sky(d):
    up = d[..., 1]
    horizon = np.array([0.85, 0.8, 0.7])
    zenith = np.array([0.15, 0.35, 0.8])
    ground = np.array([0.25, 0.2, 0.15])
    k = np.clip(up, 0, 1)[..., None]
    c = np.where(up[..., None] >= 0, horizon * (1 - k) + zenith * k, ground)
    # Lines of constant longitude and latitude every 22.5 degrees.
    lon = np.degrees(np.arctan2(d[..., 0], d[..., 2]))
    lat = np.degrees(np.arcsin(np.clip(up, -1, 1)))
    near = lambda a: np.abs((a + 11.25) % 22.5 - 11.25) < 1.2
    line = (near(lon) | near(lat))[..., None]
    return np.where(line, c * 0.55, c)


def cross():
    img = np.zeros((3 * N, 4 * N, 4), dtype=np.uint8)
    idx = (np.arange(N) + 0.5) / N
    s, t = np.meshgrid(idx, idx)  # row j of a face is t = (j + 0.5) / N
    for face, (col, row) in enumerate(TILES):
        rgb = sky(direction(face, s, t))
        tile = np.concatenate([rgb, np.ones_like(rgb[..., :1])], axis=-1)
        img[row * N:(row + 1) * N, col * N:(col + 1) * N] = np.round(tile * 255).astype(np.uint8)
    Image.fromarray(img, 'RGBA').save(os.path.join(HERE, 'sky-cross.png'))


def occluders():
    m = 64
    c = (np.arange(m) + 0.5) / m
    u, v = np.meshgrid(c, c)  # row j is v = (j + 0.5) / m
    d = 0.55 + 0.3 * u
    for (x, y, r, z) in [(0.3, 0.3, 0.14, 0.25), (0.7, 0.55, 0.18, 0.35), (0.4, 0.78, 0.1, 0.3)]:
        d = np.where((u - x) ** 2 + (v - y) ** 2 < r * r, z, d)
    # A PNG's first row is v = 0 (texshade's row 0).
    Image.fromarray(np.round(d * 65535).astype(np.uint16)).save(os.path.join(HERE, 'occluder16.png'))
    rho = np.hypot(u - 0.5, v - 0.5)
    ring = np.where((rho > 0.25) & (rho < 0.32), 0.3, 0.95).astype('<f4')
    with open(os.path.join(HERE, 'occluder.pfm'), 'wb') as f:
        f.write(b'Pf\n%d %d\n-1.0\n' % (m, m))
        f.write(ring.tobytes())  # row 0 first: PFM's bottom row, v = 0


if __name__ == '__main__':
    cross()
    occluders()
