"""Navigation episodes: the fixed, committed episode sets in ``tasks/`` and how they are made.

An episode fixes a house, a start pose and a goal, and carries the start geodesic distance and a
reference shortest path (so instruction following can be built on the same episodes). Episode
sets are generated deterministically from ``(task, split)`` and committed as JSON under
``tasks/<task>/<split>.json``; ``crl-bench episodes`` regenerates them and a test proves that
regeneration reproduces the committed files. A task names its sets in ``EPISODE_SETS``
(:class:`EpisodeSet`): by default one per downstream scene split (``train``, ``val``, ``test``);
InstructionNav has ``train``, ``val_seen`` (other episodes in the train houses) and ``val_unseen``.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from crl_bench.scenes.house import SPLIT_SIZES, SPLITS, check_split, generate_house

TASKS_DIR = Path(__file__).resolve().parents[2] / "tasks"
"""Where the committed episode sets live."""



@dataclass(frozen=True)
class EpisodeSet:
    """A fixed episode set: the scene split its houses come from (the first ``n_houses`` of it) and
    the episodes drawn per house."""

    scene_split: str
    n_houses: int
    per_house: int


EPISODE_SETS = {"train": EpisodeSet("train", 100, 10), "val": EpisodeSet("val", 25, 4),
                "test": EpisodeSet("test", 50, 4)}
"""The fixed episode sets of a task unless it declares its own (``NavEnv.EPISODE_SETS``)."""
EPISODE_SET_SIZES = {name: (s.n_houses, s.per_house) for name, s in EPISODE_SETS.items()}
"""(number of houses, episodes per house) of each default set (derived from :data:`EPISODE_SETS`)."""

EPISODE_FORMAT_VERSION = 1


@dataclass
class Episode:
    """One navigation episode (positions in metres, headings in radians, 0 = +x, CCW)."""

    episode_id: str
    task: str
    split: str
    house_index: int
    start_position: tuple[float, float]
    start_heading: float
    goal: dict
    start_geodesic_distance: float
    reference_path: list[tuple[float, float]] = field(default_factory=list)

    @classmethod
    def from_dict(cls, d: dict) -> Episode:
        return cls(**{**d, "start_position": tuple(d["start_position"]),
                      "reference_path": [tuple(p) for p in d["reference_path"]]})


def episode_file(task: str, split: str) -> Path:
    """Path of the committed episode set of ``task`` on ``split``."""
    return TASKS_DIR / task / f"{split}.json"


def load_episodes(task: str, split: str) -> list[Episode]:
    """Load the committed episode set; a clear error if it is missing or malformed."""
    path = episode_file(task, split)
    if not path.exists():
        raise FileNotFoundError(
            f"no episode set for task {task!r} split {split!r} at {path}; "
            f"run `crl-bench episodes --task {task}` to generate it")
    data = json.loads(path.read_text())
    if data.get("format_version") != EPISODE_FORMAT_VERSION:
        raise ValueError(f"{path}: format_version {data.get('format_version')} != {EPISODE_FORMAT_VERSION}")
    out = []
    for i, e in enumerate(data.get("episodes", [])):
        try:
            out.append(Episode.from_dict(e))
        except (KeyError, TypeError) as err:
            raise ValueError(f"{path}: episode {i} is malformed ({type(err).__name__}: {err}); regenerate the set "
                             f"with crl-bench episodes --task {task} --split {split}") from None
    return out


def _round(x, nd=3):
    return float(np.round(float(x), nd))


def simplify_path(points: np.ndarray, tol: float = 1e-6) -> np.ndarray:
    """Keep only the turning points of a polyline of grid cell centres."""
    if len(points) <= 2:
        return points
    keep = [0]
    for i in range(1, len(points) - 1):
        a, b, c = points[keep[-1]], points[i], points[i + 1]
        cross = (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])
        if abs(cross) > tol:
            keep.append(i)
    keep.append(len(points) - 1)
    return points[keep]


def generate_episodes(task_cls, split: str, n_houses: int, per_house: int) -> list[Episode]:
    """Generate the episode set ``split`` of a task class (deterministic), in the houses of its
    scene split (``task_cls.scene_split_of``).

    For each house: draw a start cell uniformly among navigable cells and a heading, ask the task
    for a goal (``task_cls.sample_goal``), and keep the episode only if the goal is reachable, the
    start geodesic distance lies in ``task_cls.EPISODE_DISTANCE_RANGE`` and the task accepts it
    (``task_cls.finish_episode``, which may also complete it: InstructionNav's instruction). A task
    without a goal (``explore``) keeps every start (start distance 0, no reference path).
    """
    scene = task_cls.scene_split_of(split)
    check_split(scene)
    n_houses = min(n_houses, SPLIT_SIZES[scene])
    episodes = []
    lo, hi = task_cls.EPISODE_DISTANCE_RANGE
    # a set named after its scene split keeps the seed of the first tasks' committed sets
    set_seed = [] if split == scene else [ord(c) for c in split]
    for h in range(n_houses):
        house = generate_house(scene, h, task_cls.HOUSE_CONFIG)
        grid = house.grid(task_cls.AGENT_RADIUS)
        rng = np.random.default_rng([SPLITS.index(scene), h, 7919, len(task_cls.TASK_NAME)]
                                    + [ord(c) for c in task_cls.TASK_NAME] + set_seed)
        nav_cells = np.argwhere(grid.nav)
        made, attempts = 0, 0
        while made < per_house and attempts < 200 * per_house:
            attempts += 1
            goal = task_cls.sample_goal(house, grid, rng)
            if goal is None:
                continue
            if not task_cls.HAS_GOAL:
                start = nav_cells[rng.integers(len(nav_cells))]
                heading = float(rng.uniform(-np.pi, np.pi))
                xy = grid.to_world(start)
                episodes.append(Episode(
                    episode_id=f"{task_cls.TASK_NAME}-{split}-{h:04d}-{made:02d}", task=task_cls.TASK_NAME,
                    split=split, house_index=h, start_position=(_round(xy[0]), _round(xy[1])),
                    start_heading=_round(heading, 4), goal={}, start_geodesic_distance=0.0))
                made += 1
                continue
            sources = task_cls.goal_cells(house, grid, goal)
            if len(sources) == 0:
                continue
            dist = grid.distance_field(sources)
            ok = np.isfinite(dist[nav_cells[:, 0], nav_cells[:, 1]])
            d = dist[nav_cells[:, 0], nav_cells[:, 1]]
            cand = nav_cells[ok & (d >= lo) & (d <= hi)]
            if len(cand) == 0:
                continue
            start = cand[rng.integers(len(cand))]
            heading = float(rng.uniform(-np.pi, np.pi))
            path = grid.to_world(simplify_path(grid.shortest_path(start, sources)))
            xy = grid.to_world(start)
            episode = task_cls.finish_episode(house, grid, Episode(
                episode_id=f"{task_cls.TASK_NAME}-{split}-{h:04d}-{made:02d}",
                task=task_cls.TASK_NAME, split=split, house_index=h,
                start_position=(_round(xy[0]), _round(xy[1])), start_heading=_round(heading, 4),
                goal=goal, start_geodesic_distance=_round(dist[start[0], start[1]], 4),
                reference_path=[(_round(p[0]), _round(p[1])) for p in path]), rng)
            if episode is None:
                continue
            episodes.append(episode)
            made += 1
    return episodes


def episodes_to_json(episodes: list[Episode]) -> str:
    """The canonical JSON text of an episode set (what is committed)."""
    return json.dumps({"format_version": EPISODE_FORMAT_VERSION,
                       "episodes": [asdict(e) for e in episodes]}, indent=0, sort_keys=True) + "\n"


def write_episode_set(task_cls, split: str) -> list[Path]:
    """Regenerate and write the committed episode set ``split`` of a task (one of its
    ``EPISODE_SETS``), then the files the task derives from it (``task_cls.write_derived_files``:
    InstructionNav's vocabulary, from ``train``). Returns the paths written, the episode file first."""
    if split not in task_cls.EPISODE_SETS:
        raise ValueError(f"task {task_cls.TASK_NAME} has no episode set {split!r}; "
                         f"its sets: {', '.join(task_cls.EPISODE_SETS)}")
    spec = task_cls.EPISODE_SETS[split]
    episodes = generate_episodes(task_cls, split, spec.n_houses, spec.per_house)
    path = episode_file(task_cls.TASK_NAME, split)
    write_text_atomic(path, episodes_to_json(episodes))
    return [path, *task_cls.write_derived_files(split, episodes)]


def write_text_atomic(path: Path, text: str) -> None:
    """Write a text file so that it appears complete or not at all."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(text)
    tmp.replace(path)
