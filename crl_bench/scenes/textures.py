"""Procedural, tileable RGBA textures for floors, walls and furniture: numpy only, no files.

Every texture is a deterministic function of ``(family, seed, base_color, size)``. Patterns are built
from functions with period one texture repeat (pixel-centre coordinates ``u, v`` in ``[0, 1)``),
per-cell random tables indexed modulo the cell count, and noise synthesised in Fourier space
(integer frequencies only), so a texture wraps seamlessly left/right and top/bottom.

Image axes: columns follow ``u`` and rows follow ``v``. On a wall built with :func:`mesh.box`, ``u``
runs along the wall and ``v`` up it, so "stripes" are vertical and brick courses horizontal.

One repeat covers :data:`TILE_SIZE_M` metres; pass that as ``uv_scale`` to :func:`mesh.box`.
"""

from __future__ import annotations

import numpy as np

FLOOR_FAMILIES: tuple[str, ...] = ("wood_floor", "tiles", "carpet", "marble")
WALL_FAMILIES: tuple[str, ...] = ("plaster", "stripes", "brick", "wallpaper_dots")
FURNITURE_FAMILIES: tuple[str, ...] = ("wood", "fabric", "metal", "ceramic", "plastic", "plain", "screen")
TEXTURE_FAMILIES: tuple[str, ...] = FLOOR_FAMILIES + WALL_FAMILIES + FURNITURE_FAMILIES

# Physical size (metres) of one texture repeat: the ``uv_scale`` to pass to mesh.box / mesh.cylinder.
TILE_SIZE_M: dict[str, float] = {
    "wood_floor": 1.2,  # 6 planks of 0.2 m across, planks 0.6 m long
    "tiles": 0.6,  # 2 x 2 tiles of 0.3 m
    "carpet": 0.5,
    "marble": 1.2,
    "plaster": 2.0,
    "stripes": 1.0,
    "brick": 0.8,  # 4 bricks of 0.2 m per course, 8 courses of 0.1 m
    "wallpaper_dots": 0.5,
    "wood": 0.6,
    "fabric": 0.5,
    "metal": 0.5,
    "ceramic": 1.0,
    "plastic": 1.0,
    "plain": 1.0,
    "screen": 1.0,
}

# Plausible floor families per room type (first entries are the most typical).
FLOOR_FAMILIES_BY_ROOM: dict[str, list[str]] = {
    "bedroom": ["carpet", "wood_floor"],
    "bathroom": ["tiles", "marble"],
    "kitchen": ["tiles", "marble", "wood_floor"],
    "living_room": ["wood_floor", "carpet", "marble"],
    "dining_room": ["wood_floor", "marble", "tiles"],
    "office": ["carpet", "wood_floor"],
    "hallway": ["wood_floor", "tiles", "marble"],
}

# Wall families per room type (wet rooms may also get tiled walls).
WALL_FAMILIES_BY_ROOM: dict[str, list[str]] = {
    "bedroom": ["plaster", "stripes", "wallpaper_dots"],
    "bathroom": ["tiles", "plaster"],
    "kitchen": ["tiles", "plaster", "brick"],
    "living_room": ["plaster", "stripes", "brick", "wallpaper_dots"],
    "dining_room": ["plaster", "stripes", "wallpaper_dots"],
    "office": ["plaster", "brick", "stripes"],
    "hallway": ["plaster", "brick", "stripes"],
}


def _check_family(family: str) -> int:
    if family not in TEXTURE_FAMILIES:
        raise ValueError(f"unknown texture family {family!r}; valid families: {', '.join(TEXTURE_FAMILIES)}")
    return TEXTURE_FAMILIES.index(family)


def _grid(size: int) -> tuple[np.ndarray, np.ndarray]:
    """Pixel-centre coordinates ``(U, V)`` in [0, 1): U varies along columns, V along rows."""
    t = (np.arange(size, dtype=np.float64) + 0.5) / size
    return np.meshgrid(t, t)


def _noise(rng: np.random.Generator, size: int, beta: float = 2.0, stretch=(1.0, 1.0),
           fmax: float | None = None) -> np.ndarray:
    """Periodic fractal noise (zero mean, unit std) with a power spectrum ~ 1/f**beta.

    ``stretch = (su, sv)`` scales frequencies along u and v: ``su > sv`` gives streaks along u.
    ``fmax`` (cycles per repeat) softly removes finer detail.
    """
    fv = np.fft.fftfreq(size)[:, None] * size
    fu = np.fft.rfftfreq(size)[None, :] * size
    f = np.sqrt((fu * stretch[0]) ** 2 + (fv * stretch[1]) ** 2)
    f[0, 0] = np.inf
    amp = f ** (-beta / 2.0)
    if fmax is not None:
        amp = amp * np.exp(-((np.sqrt(fu**2 + fv**2) / fmax) ** 2))
    spec = (rng.standard_normal(amp.shape) + 1j * rng.standard_normal(amp.shape)) * amp
    n = np.fft.irfft2(spec, s=(size, size))
    std = n.std()
    return (n - n.mean()) / (std if std > 0 else 1.0)


def _line(x: np.ndarray, half_width: float, px: float) -> np.ndarray:
    """Anti-aliased mask (0..1) of lines at the integers of ``x``; ``px`` is one pixel in x units."""
    d = np.abs(x - np.round(x))
    hw = max(half_width, 0.5 * px)
    return np.clip((hw - d) / px + 0.5, 0.0, 1.0)


def _shade(base: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Brighten (p > 0, towards white) or darken (p < 0, towards black) ``base``: (H, W, 3)."""
    p = np.clip(p, -1.0, 1.0)[..., None]
    return np.where(p > 0, base + (1.0 - base) * p, base * (1.0 + p))


def _blend(img: np.ndarray, color, mask: np.ndarray) -> np.ndarray:
    m = mask[..., None]
    return img * (1.0 - m) + np.asarray(color, dtype=np.float64) * m


def _contrast_color(base: np.ndarray, amount: float) -> np.ndarray:
    """A grey-ish colour that stands out against ``base`` (darker on light bases, lighter on dark)."""
    target = np.full(3, 0.35) if base.mean() > 0.5 else np.full(3, 0.85)
    return base * (1.0 - amount) + target * amount


def _grain(rng, size, U, V, rings: float) -> np.ndarray:
    """Wood grain: streaks along u plus wavy growth rings, periodic."""
    streak = _noise(rng, size, beta=1.2, stretch=(10.0, 1.0))
    warp = _noise(rng, size, beta=3.0)
    ring = np.sin(2 * np.pi * (rings * V + np.round(rings * 0.25) * U) + 1.8 * warp)
    return 0.55 * streak + 0.45 * ring


# ------------------------------------------------------------------ floor families
def _wood_floor(rng, size, base, U, V):
    rows, per_row = 6, 2
    px = 1.0 / size
    y = V * rows
    row = np.floor(y).astype(int) % rows
    offsets = rng.uniform(0, 1, rows)
    x = U * per_row + offsets[row]
    plank = np.floor(x).astype(int) % per_row
    pid = row * per_row + plank
    tone = np.clip(rng.normal(0.0, 0.08, rows * per_row), -0.15, 0.15)
    grain = _grain(rng, size, U, V, rings=rows * 2.0)
    # give every plank its own stretch of grain (gather with per-plank shifts, modulo the size)
    dr = rng.integers(0, size, rows * per_row)[pid]
    dc = rng.integers(0, size, rows * per_row)[pid]
    ii, jj = np.indices((size, size))
    grain = grain[(ii + dr) % size, (jj + dc) % size]
    img = _shade(base, tone[pid] + 0.13 * grain)
    seams = np.maximum(_line(y, 0.02, px * rows), _line(x, 0.01, px * per_row))
    return _blend(img, base * 0.35, seams)


def _tiles(rng, size, base, U, V, n: int = 2):
    px = 1.0 / size
    x, y = U * n, V * n
    tid = (np.floor(x).astype(int) % n) * n + np.floor(y).astype(int) % n
    tone = rng.normal(0.0, 0.05, n * n)
    img = _shade(base, tone[tid] + 0.04 * _noise(rng, size, beta=2.5))
    grout = np.maximum(_line(x, 0.03, px * n), _line(y, 0.03, px * n))
    return _blend(img, _contrast_color(base, 0.7), grout)


def _carpet(rng, size, base, U, V):
    fine = _noise(rng, size, beta=0.3)
    mottle = _noise(rng, size, beta=3.0)
    return _shade(base, 0.16 * fine + 0.1 * mottle)


def _marble(rng, size, base, U, V):
    turb = _noise(rng, size, beta=4.0, fmax=6.0)
    k = int(rng.integers(1, 3))
    phase = k * U + V + 0.18 * turb  # vein centres where the phase is an integer
    d = np.abs(phase - np.round(phase)) / (1.5 / size)  # distance in ~pixels
    veins = np.exp(-(d**2)) + 0.4 * np.exp(-((d / 3.0) ** 2))
    img = _shade(base, 0.05 * _noise(rng, size, beta=3.5) + 0.015 * _noise(rng, size, beta=1.0))
    return _blend(img, _contrast_color(base, 0.5), np.clip(0.7 * veins, 0.0, 1.0))


# ------------------------------------------------------------------ wall families
def _plaster(rng, size, base, U, V):
    return _shade(base, 0.05 * _noise(rng, size, beta=2.5) + 0.035 * _noise(rng, size, beta=0.8))


def _stripes(rng, size, base, U, V):
    k = int(rng.choice([3, 4, 5, 6]))
    s = np.cos(2 * np.pi * k * U)
    band = np.clip(s * 4.0, -1.0, 1.0)  # soft-edged square wave
    pin = _line(U * k, 0.03, k / size)  # thin dark pinstripe in the middle of each light band
    p = 0.09 * band - 0.15 * pin + 0.025 * _noise(rng, size, beta=2.0)
    return _shade(base, p)


def _brick(rng, size, base, U, V):
    courses, per_course = 8, 4
    px = 1.0 / size
    y = V * courses
    row = np.floor(y).astype(int) % courses
    x = U * per_course + 0.5 * (row % 2)
    bid = row * per_course + np.floor(x).astype(int) % per_course
    tone = rng.normal(0.0, 0.1, courses * per_course)
    img = _shade(base, tone[bid] + 0.07 * _noise(rng, size, beta=1.0))
    mortar = np.maximum(_line(y, 0.06, px * courses), _line(x, 0.03, px * per_course))
    mortar_col = np.array([0.78, 0.76, 0.72]) if base.mean() < 0.6 else np.array([0.45, 0.43, 0.4])
    return _blend(img, mortar_col, mortar)


def _wallpaper_dots(rng, size, base, U, V):
    n = int(rng.choice([4, 6, 8]))  # dots per repeat (rows kept even so the row offset wraps)
    x, y = U * n, V * n
    row = np.floor(y).astype(int) % n
    x = x + 0.5 * (row % 2)
    dx, dy = x - np.floor(x) - 0.5, y - np.floor(y) - 0.5
    r = np.sqrt(dx**2 + dy**2)
    radius = rng.uniform(0.14, 0.24)
    dot = np.clip((radius - r) * size / n + 0.5, 0.0, 1.0)
    img = _shade(base, 0.02 * _noise(rng, size, beta=2.0))
    dot_col = _contrast_color(base, 0.45)
    return _blend(img, dot_col, dot)


# ------------------------------------------------------------------ furniture families
def _wood(rng, size, base, U, V):
    return _shade(base, 0.1 * _grain(rng, size, U, V, rings=4.0) + 0.03 * _noise(rng, size, beta=3.0))


def _fabric(rng, size, base, U, V):
    n = max(2, size // 4)
    cu, cv = np.cos(2 * np.pi * n * U), np.cos(2 * np.pi * n * V)
    weave = 0.5 * (np.sign(cu) * cv + cu * np.sign(cv))  # over-under threads
    fuzz = 0.06 * _noise(rng, size, beta=0.5) + 0.05 * _noise(rng, size, beta=3.0)
    return _shade(base, 0.06 * weave + fuzz)


def _metal(rng, size, base, U, V):
    brushed = _noise(rng, size, beta=1.0, stretch=(16.0, 1.0))
    return _shade(base, 0.07 * brushed + 0.025 * _noise(rng, size, beta=3.0))


def _ceramic(rng, size, base, U, V):
    return _shade(base, 0.025 * _noise(rng, size, beta=3.0) + 0.01 * _noise(rng, size, beta=0.5))


def _plastic(rng, size, base, U, V):
    return _shade(base, 0.03 * _noise(rng, size, beta=2.0) + 0.015 * _noise(rng, size, beta=0.3))


def _plain(rng, size, base, U, V):
    return _shade(base, 0.01 * _noise(rng, size, beta=2.0))


def _screen(rng, size, base, U, V):
    scan = np.cos(2 * np.pi * max(2, size // 4) * V)
    return _shade(base, 0.03 * scan + 0.05 * _noise(rng, size, beta=3.0))


_BUILDERS = {
    "wood_floor": _wood_floor, "tiles": _tiles, "carpet": _carpet, "marble": _marble,
    "plaster": _plaster, "stripes": _stripes, "brick": _brick, "wallpaper_dots": _wallpaper_dots,
    "wood": _wood, "fabric": _fabric, "metal": _metal, "ceramic": _ceramic, "plastic": _plastic,
    "plain": _plain, "screen": _screen,
}


def make_texture(
    family: str, seed: int, base_color: tuple[float, float, float], size: int = 64
) -> np.ndarray:
    """A tileable ``(size, size, 4)`` uint8 RGBA texture of ``family`` tinted by ``base_color``.

    ``base_color`` is RGB (or RGBA; alpha is ignored) in 0..1. The result is deterministic in all
    arguments and fully opaque. Raises ``ValueError`` for an unknown family.
    """
    fid = _check_family(family)
    if int(size) < 4:
        raise ValueError(f"texture size must be >= 4, got {size}")
    size = int(size)
    base = np.clip(np.asarray(base_color, dtype=np.float64).reshape(-1)[:3], 0.0, 1.0)
    if base.shape != (3,):
        raise ValueError(f"base_color must have 3 components, got {base_color!r}")
    rng = np.random.default_rng([int(seed) % (2**63), fid])
    U, V = _grid(size)
    rgb = _BUILDERS[family](rng, size, base, U, V)
    out = np.empty((size, size, 4), dtype=np.uint8)
    out[..., :3] = np.clip(np.round(rgb * 255.0), 0, 255).astype(np.uint8)
    out[..., 3] = 255
    return out
