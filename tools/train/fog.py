"""The paper's smoke augmentation for the RGB inputs (guidance branch and RGB-only control):
synthetic fog (Beer-Lambert, Perlin-modulated density) and occlusion."""
import numpy as np
import torch

from models import MAX_DEPTH_M


def _fade(t):
    return t * t * t * (t * (t * 6 - 15) + 10)


def perlin(h, w, res, rng):
    """2D gradient (Perlin) noise in about [-1, 1] on an h x w grid with res = (ry, rx) cells."""
    ry, rx = res
    ang = rng.uniform(0, 2 * np.pi, size=(ry + 1, rx + 1))
    gx, gy = np.cos(ang), np.sin(ang)
    y = np.linspace(0, ry, h, endpoint=False)
    x = np.linspace(0, rx, w, endpoint=False)
    Y, X = np.meshgrid(y, x, indexing="ij")
    y0, x0 = Y.astype(int), X.astype(int)
    fy, fx = Y - y0, X - x0

    def dot(dy, dx):
        return gx[y0 + dy, x0 + dx] * (fx - dx) + gy[y0 + dy, x0 + dx] * (fy - dy)

    u, v = _fade(fx), _fade(fy)
    n0 = dot(0, 0) * (1 - u) + dot(0, 1) * u
    n1 = dot(1, 0) * (1 - u) + dot(1, 1) * u
    return (n0 * (1 - v) + n1 * v) * np.sqrt(2)


def fog_density(h, w, rng, octaves=((2, 4), (4, 8), (8, 16))):
    n = sum(perlin(h, w, r, rng) * 0.5 ** i for i, r in enumerate(octaves))
    return np.clip(1.0 + 0.6 * n, 0.2, 2.0)  # multiplicative modulation of beta, mean ~1


def synthetic_fog(img, depth_m, rng):
    """img float [H,W,3] in [0,1]; depth_m [H,W] with NaN -> 11.18 m. I = J T + A (1 - T),
    T = exp(-beta * m(x) * d), beta ~ U[0.08, 0.32] 1/m, grey airlight A ~ U[0.8, 0.95]."""
    h, w = depth_m.shape
    d = np.nan_to_num(depth_m, nan=MAX_DEPTH_M)
    beta = rng.uniform(0.08, 0.32)
    T = np.exp(-beta * fog_density(h, w, rng) * d)[..., None]
    A = rng.uniform(0.8, 0.95)
    return (img * T + A * (1 - T)).astype(np.float32)


def occlusion(h, w, rng):
    return np.full((h, w, 3), rng.integers(200, 256) / 255.0, np.float32)


CLEAR_IR = 500.0  # the simulator's clear air reads 400 (± its sensor noise, about 50)


def sample_rgb(rgb_u8, clear_u8, depth_m, ir, rng):
    """Paper's Stage-3 sampling: real-smoke frames (IR >= 500) are used as rendered, without
    additional degradation; each clear frame is unmodified (60 %), synthetically fogged (30 %)
    or fully occluded (10 %). Returns float32 [H,W,3] in [0,1]."""
    if ir >= CLEAR_IR:
        return rgb_u8.astype(np.float32) / 255.0
    img = clear_u8.astype(np.float32) / 255.0
    u = rng.random()
    if u < 0.6:
        return img
    if u < 0.9:
        return synthetic_fog(img, depth_m, rng)
    return occlusion(*img.shape[:2], rng)


def rgb_batch(s, idx, rng):
    """sample_rgb for every frame of a batch: float [B, 3, H, W] in [0, 1]."""
    out = [sample_rgb(s.rgb[i], s.clear[i], s.depth[i], float(s.smoke[i, 0]), rng) for i in idx]
    return torch.from_numpy(np.stack(out)).permute(0, 3, 1, 2).contiguous()
