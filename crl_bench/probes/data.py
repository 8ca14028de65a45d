"""Probe data sets: frames rendered in held-out houses with simulator labels, cached on disk.

Three frame sets, each one ``.npz`` file (uint8 frames and integer/bool/float label arrays, read
with ``np.load(allow_pickle=False)``) plus one ``manifest.json`` (code version, settings, label
counts):

* ``room.npz`` - balanced over room types: for each room type present (the label space is the 7
  types of :data:`crl_bench.scenes.furniture.ROOM_TYPES`, but no default val or test house has a
  ``hallway``, so 6 occur and chance is 1/6), ``room_per_class`` frames per split, each from a
  house drawn uniformly among the houses with such a room, a room of that type, a navigable cell
  of it (away from its walls) and a uniform heading;
* ``free.npz`` - balanced over the free-space-ahead bins (``free_per_bin`` per bin and split),
  by rejection sampling of uniform poses;
* ``place.npz`` - same-place retrieval in test houses: per house ``anchors`` query poses, each with
  a positive (within 1 m and 30 degrees of it, in line of sight) and ``distractors`` further poses;
  every frame of a house that is not a query's positive is another place for it (more than 2 m or
  60 degrees away).

Every frame carries every label (room type, object presence, free distance and bin, pose, house).
Parts: ``fit`` and ``stop`` are disjoint sets of ``val`` houses (fitting and early stopping),
``test`` the ``test`` houses the numbers are reported on. Frames are rendered with the real env
(``CRL-Explore-v0``, camera level), one house load per house; poses come from a seeded
generator before anything renders, so the same settings give the same files.
"""

from __future__ import annotations

import json
import math
import subprocess
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from crl_bench.probes import labels as L
from crl_bench.scenes.house import SPLIT_SIZES, generate_house

__all__ = ["PARTS", "ProbeDataConfig", "ProbeDataError", "build_probe_data", "load_probe_data", "sample_poses"]

PARTS = ("fit", "stop", "test")
"""Part codes of the ``part`` array: 0 fit (val houses), 1 stop (val houses), 2 test (test houses)."""
SETS = ("room", "free", "place")
MANIFEST = "manifest.json"
FORMAT_VERSION = 1
AGENT_RADIUS = 0.18  # NavEnv.AGENT_RADIUS: poses are where the agent can stand
ROOM_MARGIN = 0.3  # room-type poses keep this far (m) inside the room's footprint (no door ambiguity)
PLACE_POSITIVE = (1.0, math.radians(30.0))  # same place: within 1 m and 30 degrees
PLACE_OTHER = (2.0, math.radians(60.0))  # another place: more than 2 m or 60 degrees away


class ProbeDataError(ValueError):
    """Probe data missing, stale or built with settings that do not fit the request."""


@dataclass(frozen=True)
class ProbeDataConfig:
    """Settings of the probe data sets (all in the manifest; the defaults are the benchmark's)."""

    image_size: int = 64
    """Frame side in pixels (must equal the probed encoders' input size)."""
    seed: int = 0
    """Seed of every pose drawn."""
    val_houses: tuple[int, ...] = tuple(range(25))
    """``val`` houses (indices) for fitting and early stopping (the fixed episode sets cover 0-24)."""
    test_houses: tuple[int, ...] = tuple(range(50))
    """``test`` houses (indices) the probes are reported on."""
    stop_fraction: float = 0.25
    """Fraction of the val houses held out for early stopping."""
    room_per_class: int = 500
    """Room-type frames per room type and split (val: split between fit and stop)."""
    free_per_bin: int = 400
    """Free-space frames per bin and split."""
    anchors: int = 12
    """Same-place queries per test house."""
    distractors: int = 12
    """Extra other-place frames per test house."""
    shader: str = "lambert"
    """Camera shader pack of the env."""
    extra: dict = field(default_factory=dict)
    """Free-form notes kept in the manifest."""


CODE_PATHS = ("crl_bench", "tasks", "assets")
"""What moves a number: the package, the fixed episode sets and the object specs (not data files
such as the leaderboard's ``leaderboard.jsonl``, which every submission rewrites)."""


def code_version(root: Path | None = None) -> str:
    """``git describe --always`` of the source tree (``root``: this package's checkout), ``-dirty``
    where :data:`CODE_PATHS` differ from the commit (other files do not count), else the package
    version."""
    import crl_bench

    root = Path(__file__).resolve().parents[2] if root is None else Path(root)
    try:
        out = subprocess.run(["git", "describe", "--always"], cwd=root, capture_output=True, text=True, timeout=10)
        status = subprocess.run(["git", "status", "--porcelain", "--", *CODE_PATHS], cwd=root,
                                capture_output=True, text=True, timeout=10)
        if out.returncode == 0 and out.stdout.strip() and status.returncode == 0:
            return f"{crl_bench.__version__}+{out.stdout.strip()}{'-dirty' if status.stdout.strip() else ''}"
    except (OSError, subprocess.SubprocessError):
        pass
    return crl_bench.__version__


# ------------------------------------------------------------------------------------ pose sampling
class _HouseCells:
    """Navigable cells of a house with their world positions and room types."""

    def __init__(self, split: str, index: int):
        self.house = generate_house(split, index)
        grid = self.house.grid(AGENT_RADIUS)
        self.nav = grid.nav
        self.xy = grid.to_world(np.argwhere(grid.nav))
        self.room = np.full(len(self.xy), -1, dtype=np.int64)  # room id, -1 near a wall
        for r in self.house.rooms:
            x0, y0, x1, y1 = r.bounds
            m = ROOM_MARGIN
            inside = ((self.xy[:, 0] > x0 + m) & (self.xy[:, 0] < x1 - m)
                      & (self.xy[:, 1] > y0 + m) & (self.xy[:, 1] < y1 - m))
            self.room[inside] = r.id
        self.cells_of_room = {r.id: np.nonzero(self.room == r.id)[0] for r in self.house.rooms}
        self.rooms_of_type: dict[int, list[int]] = {}
        for r in self.house.rooms:
            if len(self.cells_of_room[r.id]):
                self.rooms_of_type.setdefault(L.ROOM_TYPES.index(r.type), []).append(r.id)
        self.types = set(self.rooms_of_type)

    def navigable(self, xy) -> bool:
        res = self.house.config.grid_resolution
        ix, iy = int(math.floor(xy[0] / res)), int(math.floor(xy[1] / res))
        return 0 <= iy < self.nav.shape[0] and 0 <= ix < self.nav.shape[1] and bool(self.nav[iy, ix])


def _split_val_houses(cells: dict[int, _HouseCells], houses, frac: float, rng) -> tuple[list[int], list[int]]:
    """(fit, stop) houses: about ``frac`` of them to stop, chosen so both cover every room type."""
    order = [houses[i] for i in rng.permutation(len(houses))]
    n_stop = max(1, round(frac * len(houses)))
    stop, covered = [], set()
    for h in order:  # first the houses that bring a room type the stop set lacks
        if len(stop) < n_stop and cells[h].types - covered:
            stop.append(h)
            covered |= cells[h].types
    stop += [h for h in order if h not in stop][: max(0, n_stop - len(stop))]
    fit = [h for h in order if h not in stop]
    if not fit:
        raise ProbeDataError(f"need at least 2 val houses (fit and stop), got {list(houses)}")
    return sorted(fit), sorted(stop)


def _angle_diff(a, b):
    return np.abs((np.asarray(a) - np.asarray(b) + np.pi) % (2 * np.pi) - np.pi)


def _other_place(pose, others: list) -> bool:
    if not others:
        return True
    o = np.asarray(others)
    far = np.linalg.norm(o[:, :2] - pose[:2], axis=1) > PLACE_OTHER[0]
    return bool(np.all(far | (_angle_diff(o[:, 2], pose[2]) > PLACE_OTHER[1])))


def _room_poses(cells, houses, n_per_class: int, rng, part: int) -> list[tuple]:
    out = []
    for t in range(len(L.ROOM_TYPES)):
        having = [h for h in houses if t in cells[h].types]
        if not having:
            continue
        for _ in range(n_per_class):
            c = cells[having[int(rng.integers(len(having)))]]
            rooms = c.rooms_of_type[t]
            idx = c.cells_of_room[rooms[int(rng.integers(len(rooms)))]]
            xy = c.xy[idx[int(rng.integers(len(idx)))]]
            out.append((c.house.index, part, float(xy[0]), float(xy[1]), float(rng.uniform(-np.pi, np.pi)), -1, -1))
    return out


def _free_poses(cells, houses, n_per_bin: int, rng, part: int) -> list[tuple]:
    n_bins = len(L.FREE_SPACE_EDGES) + 1
    got: list[list[tuple]] = [[] for _ in range(n_bins)]
    for _ in range(200):
        if min(len(g) for g in got) >= n_per_bin:
            break
        c = cells[houses[int(rng.integers(len(houses)))]]
        k = rng.integers(len(c.xy), size=256)
        head = rng.uniform(-np.pi, np.pi, size=256)
        bins = L.free_space_bin(L.free_distance(c.house, c.xy[k], head))
        for j, b, hd in zip(k, bins, head):
            if len(got[b]) < n_per_bin:
                got[b].append((c.house.index, part, float(c.xy[j, 0]), float(c.xy[j, 1]), float(hd), -1, -1))
    if min(len(g) for g in got) < n_per_bin:
        raise ProbeDataError(f"free-space bins could not be filled to {n_per_bin} each: {[len(g) for g in got]}")
    return [p for g in got for p in g]


def _place_poses(c: _HouseCells, anchors: int, distractors: int, rng) -> list[tuple]:
    """Queries (role 0), their positives (role 1, same pair id) and distractors (role 2) of a house."""
    placed: list[np.ndarray] = []
    out = []

    def draw():
        xy = c.xy[int(rng.integers(len(c.xy)))]
        return np.array([xy[0], xy[1], rng.uniform(-np.pi, np.pi)])

    for pair in range(anchors):
        for _ in range(200):
            q = draw()
            r, a = PLACE_POSITIVE[0] * math.sqrt(rng.random()), rng.uniform(0, 2 * np.pi)
            p = q + [r * math.cos(a), r * math.sin(a), rng.uniform(-PLACE_POSITIVE[1], PLACE_POSITIVE[1])]
            p[2] = (p[2] + np.pi) % (2 * np.pi) - np.pi
            if not (c.navigable(p) and _other_place(q, placed) and _other_place(p, placed)):
                continue
            if not L._line_of_sight(c.house, q[:2], p[None, :2])[0]:
                continue
            placed += [q, p]
            out += [(c.house.index, 2, *map(float, q), 0, pair), (c.house.index, 2, *map(float, p), 1, pair)]
            break
    for _ in range(distractors):
        for _ in range(200):
            d = draw()
            if _other_place(d, placed):
                placed.append(d)
                out.append((c.house.index, 2, *map(float, d), 2, -1))
                break
    return out


def sample_poses(cfg: ProbeDataConfig) -> dict[str, np.ndarray]:
    """The poses of every frame set, ``{set: (N, 7) float64}`` with columns house, part, x, y,
    heading, role, pair (role/pair: same-place only, else -1); deterministic in ``cfg``."""
    for split, houses in (("val", cfg.val_houses), ("test", cfg.test_houses)):
        bad = [h for h in houses if not 0 <= h < SPLIT_SIZES[split]]
        if bad or not houses:
            raise ProbeDataError(f"{split} houses must be indices in 0..{SPLIT_SIZES[split] - 1}; got {list(houses)}")
    rng = np.random.default_rng(np.random.SeedSequence([cfg.seed, 13]))
    val = {h: _HouseCells("val", h) for h in cfg.val_houses}
    test = {h: _HouseCells("test", h) for h in cfg.test_houses}
    fit, stop = _split_val_houses(val, list(cfg.val_houses), cfg.stop_fraction, rng)
    n_stop = max(1, round(cfg.stop_fraction * cfg.room_per_class))
    nb_stop = max(1, round(cfg.stop_fraction * cfg.free_per_bin))
    room = (_room_poses(val, fit, cfg.room_per_class - n_stop, rng, 0) + _room_poses(val, stop, n_stop, rng, 1)
            + _room_poses(test, list(cfg.test_houses), cfg.room_per_class, rng, 2))
    free = (_free_poses(val, fit, cfg.free_per_bin - nb_stop, rng, 0) + _free_poses(val, stop, nb_stop, rng, 1)
            + _free_poses(test, list(cfg.test_houses), cfg.free_per_bin, rng, 2))
    place = [p for h in cfg.test_houses for p in _place_poses(test[h], cfg.anchors, cfg.distractors, rng)]
    return {name: np.asarray(v, dtype=np.float64).reshape(-1, 7) for name, v in
            (("room", room), ("free", free), ("place", place))}


# ------------------------------------------------------------------------------------ rendering
def _render_split(split: str, poses: dict[str, np.ndarray], cfg: ProbeDataConfig, env=None) -> dict[str, np.ndarray]:
    """Frames (N, S, S, 3) uint8 of the poses of one split, per set, one house load per house."""
    import gymnasium as gym
    import torch

    import crl_bench.tasks  # noqa: F401  (registers the tasks)

    own = env is None
    if own:
        env = gym.make("CRL-Explore-v0", split=split, episodes="fixed", image_size=cfg.image_size,
                       shader=cfg.shader)
    u = env.unwrapped
    if u.split != split or u.image_size != cfg.image_size:
        raise ProbeDataError(f"the env renders {u.split} at {u.image_size} px; need {split} at {cfg.image_size} px")
    first = {}
    for k, ep in enumerate(u.fixed_episodes):
        first.setdefault(ep.house_index, k)
    s = cfg.image_size
    frames = {name: np.zeros((len(p), s, s, 3), dtype=np.uint8) for name, p in poses.items()}
    houses = sorted({int(h) for p in poses.values() for h in p[:, 0]})
    for h in houses:
        if h not in first:
            raise ProbeDataError(f"{split} house {h} has no fixed explore episode to load it by")
        env.reset(options={"episode_index": first[h]})
        for name, p in poses.items():
            for i in np.nonzero(p[:, 0] == h)[0]:
                u.set_state_dict({"position": torch.tensor(p[i:i + 1, 2:4], dtype=torch.float32),
                                  "heading": torch.tensor(p[i:i + 1, 4], dtype=torch.float32),
                                  "pitch": torch.zeros(1)})
                frames[name][i] = u.render_rgb()[0].cpu().numpy()
    if own:
        env.close()
    return frames


def _labels(poses: np.ndarray, split_of_part) -> dict[str, np.ndarray]:
    n = len(poses)
    room = np.zeros(n, np.int64)
    objects = np.zeros((n, len(L.CATEGORIES)), bool)
    free = np.zeros(n, np.float64)
    for i, (h, part, x, y, head, _, _) in enumerate(poses):
        house = generate_house(split_of_part(int(part)), int(h))
        room[i] = L.room_type_at(house, (x, y))
        objects[i] = L.visible_objects(house, (x, y), head)
        free[i] = L.free_distance(house, np.array([[x, y]]), np.array([head]))[0]
    return {"house": poses[:, 0].astype(np.int16), "part": poses[:, 1].astype(np.int8),
            "pose": poses[:, 2:5].astype(np.float32), "role": poses[:, 5].astype(np.int8),
            "pair": poses[:, 6].astype(np.int16), "room_type": room.astype(np.int8), "objects": objects,
            "free_distance": free.astype(np.float32), "free_bin": L.free_space_bin(free).astype(np.int8)}


def build_probe_data(out: str | Path, cfg: ProbeDataConfig = ProbeDataConfig(), envs: dict | None = None) -> dict:
    """Sample, label and render the probe data sets into ``out``; returns the manifest written.

    Args:
        out: data directory (``room.npz``, ``free.npz``, ``place.npz``, ``manifest.json``).
        cfg: settings.
        envs: optional ``{"val": env, "test": env}`` of ``CRL-Explore-v0`` envs (``episodes="fixed"``,
            ``image_size=cfg.image_size``) to render with instead of making new ones.
    """
    t0 = time.perf_counter()
    poses = sample_poses(cfg)

    def split_of_part(part: int) -> str:
        return "test" if part == 2 else "val"

    frames: dict[str, np.ndarray] = {}
    for split, parts in (("val", (0, 1)), ("test", (2,))):
        sub = {name: p[np.isin(p[:, 1], parts)] for name, p in poses.items()}
        got = _render_split(split, sub, cfg, (envs or {}).get(split))
        for name in SETS:
            frames[name] = np.concatenate([frames[name], got[name]]) if name in frames else got[name]
    poses = {name: np.concatenate([p[np.isin(p[:, 1], (0, 1))], p[p[:, 1] == 2]]) for name, p in poses.items()}
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    counts = {}
    for name in SETS:
        arrays = {"frames": frames[name], **_labels(poses[name], split_of_part)}
        np.savez_compressed(out / f"{name}.npz", **arrays)
        counts[name] = _counts(arrays)
    manifest = {"format_version": FORMAT_VERSION, "code_version": code_version(),
                "settings": json.loads(json.dumps(asdict(cfg))), "label_counts": counts,
                "room_types": list(L.ROOM_TYPES), "categories": list(L.CATEGORIES),
                "free_space_edges": list(L.FREE_SPACE_EDGES), "parts": list(PARTS),
                "build_seconds": round(time.perf_counter() - t0, 1),
                "regenerate": f"crl-bench probe-data --out {out} --image-size {cfg.image_size} --seed {cfg.seed}"}
    (out / MANIFEST).write_text(json.dumps(manifest, indent=2) + "\n")
    return manifest


def _counts(a: dict[str, np.ndarray]) -> dict:
    out = {}
    for k, part in enumerate(PARTS):
        m = a["part"] == k
        if not m.any():
            continue
        out[part] = {"frames": int(m.sum()),
                     "room_type": {L.ROOM_TYPES[t]: int((a["room_type"][m] == t).sum())
                                   for t in range(len(L.ROOM_TYPES))},
                     "free_bin": {L.FREE_SPACE_NAMES[b]: int((a["free_bin"][m] == b).sum())
                                  for b in range(len(L.FREE_SPACE_NAMES))},
                     "objects": {c: int(a["objects"][m, j].sum()) for j, c in enumerate(L.CATEGORIES)}}
        if (a["role"][m] >= 0).any():
            out[part]["roles"] = {r: int((a["role"][m] == i).sum()) for i, r in
                                  enumerate(("query", "positive", "distractor"))}
    return out


def load_probe_data(data_dir: str | Path) -> tuple[dict, dict[str, dict[str, np.ndarray]]]:
    """``(manifest, {set: {array name: array}})`` of a data directory (no pickle).

    Raises:
        ProbeDataError: no manifest (the message names the command that builds one), a missing
            or unreadable set file, or a format this code does not know.
    """
    data_dir = Path(data_dir)
    mpath = data_dir / MANIFEST
    if not mpath.is_file():
        raise ProbeDataError(f"no probe data in {data_dir} (missing {MANIFEST}); build it with "
                             f"`crl-bench probe-data --out {data_dir}`")
    try:
        manifest = json.loads(mpath.read_text())
    except json.JSONDecodeError as e:
        raise ProbeDataError(f"{mpath}: not valid JSON ({e})") from e
    if manifest.get("format_version") != FORMAT_VERSION:
        raise ProbeDataError(f"{mpath}: format_version {manifest.get('format_version')!r}, this code reads "
                             f"{FORMAT_VERSION}; rebuild with `{manifest.get('regenerate', 'crl-bench probe-data')}`")
    sets = {}
    for name in SETS:
        path = data_dir / f"{name}.npz"
        try:
            with np.load(path, allow_pickle=False) as z:
                sets[name] = {k: z[k] for k in z.files}
        except (OSError, ValueError) as e:
            raise ProbeDataError(f"{path}: cannot read probe data ({e}); rebuild with "
                                 f"`{manifest.get('regenerate', 'crl-bench probe-data')}`") from e
    return manifest, sets
