"""Camera frames of the rope (OpenCV) and background subtraction to the paper's clean grayscale frames.

Coordinates: table point (u, v) ∈ [0, 1]² is at pixel (u·W - 0.5, v·H - 0.5) in OpenCV's convention (integer
coordinates at pixel centres), so the table fills the image exactly. The rope is drawn with `cv2.polylines`,
anti-aliased (LINE_AA), thickness 2, with `shift=4` (1/16 px sub-pixel precision: without it, small pokes snap to
the pixel grid).

A run has one table background (a base colour, smoothed noise and wood-like stripes) and one rope colour; each
frame adds mild lighting noise (a global gain and per-pixel noise). `subtract_background` turns a run's BGR frames
into grayscale frames in [-1, 1], rope +1, table -1: colour distance to the background, blur, an adaptive threshold,
morphological open (removes noise specks) and dilate (a support around the rope), and inside the support the blurred
distance scaled by the run's rope contrast (so the anti-aliased edges keep their sub-pixel information). For a
user's run the background is estimated as the per-pixel median of the run's frames.
"""

from __future__ import annotations

import cv2
import numpy as np

SIZE = 64
THICKNESS = 2
SHIFT = 4
_CHUNK = 128  # OpenCV (5.x) filters take at most 128 channels: frames are stacked as channels and filtered together

_TABLE_COLOURS = np.array([  # BGR: light wood, dark wood, grey, blue-grey, green felt, beige
    [120, 170, 200], [60, 100, 140], [150, 150, 150], [150, 130, 110], [80, 130, 80], [170, 200, 215]], np.float32)
_ROPE_COLOURS = np.array([[40, 40, 200], [30, 30, 150], [40, 90, 230], [60, 30, 170]], np.float32)  # reds


def to_pixels(nodes: np.ndarray, size: int = SIZE) -> np.ndarray:
    """Table coordinates (..., 2) → OpenCV pixel coordinates (x, y), integer pixel centres."""
    return nodes * size - 0.5


def _fixed_point(nodes: np.ndarray, size: int) -> np.ndarray:
    return np.round(to_pixels(nodes, size) * (1 << SHIFT)).astype(np.int32)


def backgrounds(rng: np.random.Generator, n: int, size: int = SIZE) -> tuple[np.ndarray, np.ndarray]:
    """`n` random table textures (n, size, size, 3) float32 in [0, 255] and rope colours (n, 3) float32 (BGR)."""
    base = _TABLE_COLOURS[rng.integers(0, len(_TABLE_COLOURS), n)] * rng.uniform(0.85, 1.15, (n, 1))
    # Smoothed noise: a coarse random grid resized up (bicubic), plus wood-like stripes with a wavy warp.
    coarse = rng.normal(size=(n, 6, 6)).astype(np.float32)
    smooth = np.stack([cv2.resize(c, (size, size), interpolation=cv2.INTER_CUBIC) for c in coarse])
    yy, xx = np.mgrid[0:size, 0:size].astype(np.float32) / size
    ang = rng.uniform(0, np.pi, (n, 1, 1))
    freq = rng.uniform(4, 14, (n, 1, 1))
    warp = rng.uniform(0.0, 0.15, (n, 1, 1))
    stripes = np.sin(2 * np.pi * freq * (xx * np.cos(ang) + yy * np.sin(ang) + warp * smooth) + rng.uniform(0, 6, (n, 1, 1)))
    amp_noise = rng.uniform(4, 12, (n, 1, 1))
    amp_stripes = rng.uniform(0, 12, (n, 1, 1))
    texture = amp_noise * smooth + amp_stripes * stripes  # (n, size, size)
    tint = rng.uniform(0.7, 1.3, (n, 1, 1, 3))  # texture slightly coloured
    bg = np.clip(base[:, None, None, :] + texture[..., None] * tint, 0, 255).astype(np.float32)
    rope = _ROPE_COLOURS[rng.integers(0, len(_ROPE_COLOURS), n)] * rng.uniform(0.85, 1.1, (n, 1))
    return bg, np.clip(rope, 0, 255).astype(np.float32)


def render_frames(nodes: np.ndarray, run_of: np.ndarray, bg: np.ndarray, rope: np.ndarray,
                  rng: np.random.Generator, *, gain_sd: float = 0.03, noise_sd: float = 2.5) -> np.ndarray:
    """Camera frames (N, H, W, 3) uint8 of ropes `nodes` (N, L, 2) on backgrounds `bg[run_of]` in colours
    `rope[run_of]`, with a per-frame lighting gain N(1, gain_sd) and per-pixel noise N(0, noise_sd)."""
    n, size = len(nodes), bg.shape[1]
    pts = _fixed_point(nodes, size)
    out = np.empty((n, size, size, 3), np.float32)
    for i in range(n):  # one cv2 call per frame: drawing cannot be batched
        img = bg[run_of[i]].copy()
        cv2.polylines(img, [pts[i]], False, rope[run_of[i]].tolist(), THICKNESS, cv2.LINE_AA, shift=SHIFT)
        out[i] = img
    out *= (1.0 + gain_sd * rng.standard_normal((n, 1, 1, 1), dtype=np.float32))
    out += noise_sd * rng.standard_normal(out.shape, dtype=np.float32)
    np.clip(out, 0, 255, out=out)
    return (out + 0.5).astype(np.uint8)


def render_clean(nodes: np.ndarray, size: int = SIZE) -> np.ndarray:
    """The rope alone, (N, H, W) float32 in [-1, 1] (rope +1 with anti-aliased edges, rest -1): the noise-free
    version of a processed frame, used as ground truth for background subtraction and by the exact check."""
    pts = _fixed_point(np.asarray(nodes, np.float64).reshape(-1, *np.shape(nodes)[-2:]), size)
    out = np.zeros((len(pts), size, size), np.uint8)
    for i in range(len(pts)):
        cv2.polylines(out[i], [pts[i]], False, 255, THICKNESS, cv2.LINE_AA, shift=SHIFT)
    return out.astype(np.float32) / 127.5 - 1.0


def _filter_stack(x: np.ndarray, fn) -> np.ndarray:
    """Apply a 2D OpenCV filter to (N, H, W) by stacking frames as channels, in chunks."""
    out = np.empty_like(x)
    for s in range(0, len(x), _CHUNK):
        chunk = np.ascontiguousarray(x[s:s + _CHUNK].transpose(1, 2, 0))
        r = fn(chunk)
        out[s:s + _CHUNK] = (r if r.ndim == 3 else r[..., None]).transpose(2, 0, 1)
    return out


def subtract_background(frames: np.ndarray, background: np.ndarray | None = None) -> np.ndarray:
    """One run's BGR frames (T, H, W, 3) uint8 → grayscale (T, H, W) float32 in [-1, 1], rope +1, table -1.

    `background` (H, W, 3): the run's table without the rope; None estimates it as the per-pixel median of the
    frames (which needs the rope to move enough that each pixel shows the table in most frames)."""
    f = frames.astype(np.float32)
    bg = np.median(f, axis=0) if background is None else np.asarray(background, np.float32)
    d = np.sqrt(((f - bg) ** 2).sum(axis=-1))  # colour distance (T, H, W)
    d = _filter_stack(d, lambda c: cv2.GaussianBlur(c, (3, 3), 0.7))
    # Adaptive levels for the run: the rope's contrast `hi` is a high percentile of all pixels (the rope covers
    # a few % of the image), the noise level `floor` the median (mostly table).
    hi = max(float(np.percentile(d, 99.5)), 1e-3)
    floor = float(np.median(d))
    thr = max(0.3 * hi, 3.0 * floor)
    mask = (d > thr).astype(np.uint8)
    mask = _filter_stack(mask, lambda c: cv2.morphologyEx(c, cv2.MORPH_OPEN, np.ones((2, 2), np.uint8)))
    support = _filter_stack(mask, lambda c: cv2.dilate(c, np.ones((3, 3), np.uint8)))
    # A soft knee at half the threshold: pixels at the edge of the support, which may enter or leave it from one
    # frame to the next with the noise, are already dark, so the support's flicker does not read as motion.
    lo = 0.5 * thr
    value = np.clip((d - lo) / max(0.85 * hi - lo, 1e-3), 0.0, 1.0) * support
    return (2.0 * value - 1.0).astype(np.float32)


def iou(a: np.ndarray, b: np.ndarray) -> float:
    """Intersection over union of two boolean masks (any shape)."""
    a, b = np.asarray(a, bool), np.asarray(b, bool)
    union = np.logical_or(a, b).sum()
    return float(np.logical_and(a, b).sum() / union) if union else 1.0
