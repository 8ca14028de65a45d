"""The evaluation suites: fixed, versioned, the same numbers for the same encoder.

A suite names a profile, the frozen-encoder downstream tasks and their seeds (fixed test episodes,
``crl_bench.harness.downstream.run_cell``) and whether the linear probes run
(``crl_bench.probes``, on probe data rendered once per image size and shared). Its ``version``
changes whenever anything that moves a number changes, so rows of different versions are never
ranked together. Work happens in ``<work>/<sha256>/<version>/``, cell by cell: an interrupted
``submit`` resumes the finished cells, provided the code is the version that computed them (its
``evaluation.json``), so one row never mixes two code versions. One evaluation of given weights runs
at a time (a lock file there): the same weights submitted twice at once are evaluated once, and the
second submission reads the first one's cells. The probe data, shared by every submission, is built
under a lock of its own.
"""

from __future__ import annotations

import contextlib
import json
from dataclasses import dataclass
from pathlib import Path

from crl_bench.bootstrap import mean_se
from crl_bench.files import NamedError, atomic_write_bytes, exclusive, load_json


@dataclass(frozen=True)
class Suite:
    """A leaderboard evaluation suite."""

    name: str
    version: str
    """Changes with anything that moves a number (profile settings, episode sets, probe data)."""
    profile: str
    """The downstream profile of the cells (its image size is the suite's input size)."""
    tasks: tuple[str, ...]
    """Frozen-encoder downstream tasks."""
    seeds: tuple[int, ...]
    """Downstream seeds per task."""
    probes: bool
    """Run the linear probes too (primary metric of each probe task)."""
    primary: str
    """The metric the table ranks by (higher is better)."""
    input_size: int
    """The encoders' input size the suite renders."""
    il_tasks: tuple[str, ...] = ()
    """Frozen-encoder imitation tasks (behaviour cloning of the oracle's walks,
    :mod:`crl_bench.harness.imitation`), evaluated on their ``val_seen`` and ``val_unseen`` episodes."""
    il_seeds: tuple[int, ...] = ()
    """Imitation seeds per task."""
    il_overrides: tuple[tuple[str, object], ...] = ()
    """``(field, value)`` pairs of :class:`~crl_bench.il.config.ILConfig` that the imitation cells
    change from the profile (which episodes they evaluate)."""
    shown: tuple[str, ...] = ()
    """The metrics the page and the Markdown show, in this order (empty: every metric); the store
    keeps every metric of a row either way."""


PROBES_SHOWN = ("probe_objects", "probe_room_type", "probe_free_space", "probe_same_place")
"""The four probes' primary metrics, in the page's order."""
IL_METRICS_SHOWN = ("spl", "success", "ndtw")
"""The imitation metrics the page shows per split."""


def _bc_shown(*splits: str) -> tuple[str, ...]:
    """The InstructionNav BC columns of ``splits``, each split's :data:`IL_METRICS_SHOWN` in turn."""
    return tuple(f"instructionnav_bc_{split}_{m}" for split in splits for m in IL_METRICS_SHOWN)

SUITES = {
    "small": Suite("small", "small-v3", "small", (), (), True, "probe_objects", 64,
                   il_tasks=("instructionnav",), il_seeds=(0, 1, 2),
                   il_overrides=(("eval_split", "val_unseen"), ("eval_episodes", None), ("shuffled_control", False)),
                   shown=(*PROBES_SHOWN, *_bc_shown("val_unseen"))),
    "small-v2": Suite("small-v2", "small-v2", "small", (), (), True, "probe_objects", 64,
                      il_tasks=("instructionnav",), il_seeds=(0, 1, 2),
                      shown=(*PROBES_SHOWN, *_bc_shown("val_unseen", "val_seen"))),
    "small-rl": Suite("small-rl", "small-v1", "small", ("objectnav", "imagenav"), (0, 1, 2), True, "probe_objects",
                      64),
    "smoke": Suite("smoke", "smoke-v2", "smoke", ("pointnav",), (0, 1), False, "pointnav_softspl", 64),
    "smoke-il": Suite("smoke-il", "smoke-il-v1", "smoke", (), (), False, "instructionnav_bc_val_unseen_spl", 64,
                      il_tasks=("instructionnav",), il_seeds=(0, 1)),
}
"""The suites by name.

- ``small`` (the default, the CPU-scale board): the evaluations that separate baseline encoders at
  this scale, each beyond 2 combined SE between at least one pair of the ``small`` study's
  encoders (``baselines/probe_small/``, ``baselines/instruction_small/``; the pairs: README of
  ``leaderboard/``): the four linear probes (with their 95% intervals) and InstructionNav
  behaviour cloning on frozen features, seeds 0-2, evaluated on all 100 ``val_unseen`` episodes
  (25 houses; the paper's split for instruction following) without the shuffled control
  (``small-v3``).
- ``small-v2``: the board before it, the same probes and BC cells but evaluated on the first 25
  episodes of ``val_seen`` and of ``val_unseen`` (the imitation profile's; those of ``val_unseen``
  are in 7 houses): too few to tell the rows' BC apart (``baselines/leaderboard/bc_gaps_v2.md``).
- ``small-rl``: the frozen-encoder ObjectNav and ImageNav RL cells and the probes (the first board,
  ``small-v1``: its RL cells score success 0 for every encoder at this scale, so they rank nothing).
- ``smoke``: two PointNav cells, seconds each, for tests (two, so that a resumed evaluation has a
  finished cell to keep and one to run); ``smoke-il``: two InstructionNav BC cells at ``smoke``."""


def get_suite(name: str) -> Suite:
    """A suite by name; ValueError naming the valid ones."""
    if name not in SUITES:
        raise ValueError(f"unknown suite {name!r}; valid suites: {', '.join(SUITES)}")
    return SUITES[name]


class EvaluationError(NamedError, ValueError):
    """An evaluation that cannot go on as asked (cells of another code version); the message says the fix."""


IL_LEARNER = "bc"
"""The imitation learner of the suites' imitation cells (behaviour cloning)."""
SE_KEY = "_se"
"""In a row's metrics: ``{metric: standard error over the seeds}`` of the downstream cells."""
INTERVAL_KEY = "_interval95"
"""In a row's metrics: ``{metric: [lo, hi]}``, 95% cluster-bootstrap intervals (test houses; the
imitation metrics' also resample the seeds): the probes' and :func:`il_intervals`."""

CELL_FILE = "cell.json"
"""What a finished cell (downstream or probe) holds; its presence is what ``evaluate`` skips on."""


def cell_dirs(sha256: str, suite: Suite, work: str | Path) -> list[Path]:
    """The cell directories of the evaluation of the weights ``sha256`` on ``suite`` under ``work``,
    in the order ``evaluate`` runs them: ``<work>/<sha256>/<version>/<task>/seed<k>``, then
    ``<task>-bc/seed<k>`` (imitation), then ``probe``."""
    root = Path(work) / sha256 / suite.version
    dirs = [root / task / f"seed{s}" for task in suite.tasks for s in suite.seeds]
    dirs += [root / f"{task}-{IL_LEARNER}" / f"seed{s}" for task in suite.il_tasks for s in suite.il_seeds]
    return dirs + ([root / "probe"] if suite.probes else [])


STAMP_FILE = "evaluation.json"
"""In ``<work>/<sha256>/<version>/``: the code version that computes the evaluation's cells."""


def _check_code_version(cell_root: Path, code_version: str, finished: int) -> None:
    """Record ``code_version`` as the evaluation's, or refuse to resume cells another version computed."""
    stamp = cell_root / STAMP_FILE
    before = load_json(stamp, f"delete {cell_root} to evaluate again")["code_version"] if stamp.is_file() else None
    if before is None and finished == 0:
        atomic_write_bytes(stamp, json.dumps({"code_version": code_version}).encode())
    elif before != code_version:
        raise EvaluationError(
            f"the {finished} finished cells in {cell_root} were computed by code version {before or 'unknown'}, "
            f"this is {code_version}: resuming them would mix two code versions in one row. Delete {cell_root} "
            f"to evaluate again with this code, or resume with the code of {before or 'that evaluation'}")


def evaluate(submission, suite: Suite, work: str | Path, progress: bool = True,
             code_version: str | None = None, jobs: int = 1) -> dict[str, float]:
    """Every metric of ``submission`` (a validated :class:`~crl_bench.leaderboard.validate.Submission`)
    on ``suite``: ``<task>_<metric>`` means over the seeds (their standard errors under
    :data:`SE_KEY`), ``probe_<task>`` probe primaries (their 95% intervals under :data:`INTERVAL_KEY`).

    Finished cells (see :func:`cell_dirs`) are read back, not run again; an unfinished downstream
    cell resumes from its training checkpoint. Says how many were finished before it starts.
    ``code_version`` (default: :func:`crl_bench.probes.data.code_version`) must be the one that
    computed the finished cells (:class:`EvaluationError` otherwise). Waits while another process
    evaluates the same weights on the same suite. ``jobs`` > 1 runs the imitation cells in that many
    processes at once (the probes beside them, in this one): the same numbers, each cell with one torch
    thread either way (:func:`_imitation`)."""
    from crl_bench.probes.data import code_version as current_code_version

    code_version = code_version or current_code_version()
    cell_root = Path(work) / submission.sha256 / suite.version
    with exclusive(cell_root / ".lock", f"the evaluation of {submission.sha256[:16]} on suite {suite.version}"):
        return _evaluate(submission, suite, Path(work), cell_root, progress, code_version, jobs)


def _evaluate(submission, suite: Suite, work: Path, cell_root: Path, progress: bool,
              code_version: str, jobs: int = 1) -> dict[str, float]:
    from crl_bench.harness.downstream import run_cell
    from crl_bench.harness.evaluate import metric_keys
    from crl_bench.profiles import get_downstream_profile

    dirs = cell_dirs(submission.sha256, suite, work)
    finished = sum((d / CELL_FILE).is_file() for d in dirs)
    _check_code_version(cell_root, code_version, finished)
    if finished:
        print(f"resuming the evaluation in {cell_root}: {finished} of {len(dirs)} cells finished", flush=True)
    todo = iter(dirs)  # in cell_dirs' order
    metrics: dict[str, float] = {}
    for task in suite.tasks:
        cfg = get_downstream_profile(suite.profile, task, method="submission", image_size=suite.input_size)
        cells = [run_cell(cfg.replace(seed=s), submission.path, next(todo), progress=progress) for s in suite.seeds]
        _add_over_seeds(metrics, [{f"{task}_{m}": c[m] for m in metric_keys(task)} for c in cells])
    il_cells = [(task, s, next(todo)) for task in suite.il_tasks for s in suite.il_seeds]
    workers = min(jobs, len(il_cells))
    side_by_side = workers > 1  # then one line per finished cell: progress bars of several processes would interleave
    with _imitation_runner(workers) as run:
        pending = [run(submission, suite, task, s, work, d, progress and not side_by_side) for task, s, d in il_cells]
        if suite.probes:  # beside the imitation cells when they run in other processes
            probe, intervals = _probe(submission, suite, work, next(todo))
        il = []
        for future, (_, _, d) in zip(pending, il_cells):
            il.append(future.result())
            if progress and side_by_side:
                print(f"imitation cell {d} finished", flush=True)
    for task in suite.il_tasks:
        _add_over_seeds(metrics, [c for (t, _, _), c in zip(il_cells, il) if t == task])
        found = il_intervals(task, [d for t, _, d in il_cells if t == task])
        if found:
            metrics.setdefault(INTERVAL_KEY, {}).update(found)
    if suite.probes:
        metrics.update(probe)
        metrics.setdefault(INTERVAL_KEY, {}).update(intervals)
    return metrics


IL_BOOTSTRAP = 1000
"""Bootstrap replicates of an imitation metric's 95% interval (:func:`il_intervals`)."""


def il_intervals(task: str, dirs: list[Path], n_boot: int = IL_BOOTSTRAP) -> dict[str, list[float]]:
    """``{<task>_bc_<split>_<metric>: [lo, hi]}``: the 95% interval of each imitation metric's mean
    over the seeds (the cells in ``dirs``, one per seed), as Table 1's gaps and the probes resample:
    each replicate draws the test houses (the same draw for every seed: they walk the same fixed
    episodes) and, independently, the seeds (:mod:`crl_bench.bootstrap`). Read from the cells'
    ``episodes_<split>.jsonl``; a split any cell lacks has no interval (the row then shows its ± SE)."""
    import numpy as np

    from crl_bench.bootstrap import cluster_counts, cluster_means, interval, seed_means
    from crl_bench.files import load_jsonl
    from crl_bench.harness.evaluate import redo_fix
    from crl_bench.harness.tables import house_of

    cells = [load_json(Path(d) / CELL_FILE, f"delete {d} to evaluate it again") for d in dirs]
    out: dict[str, list[float]] = {}
    for split in sorted(set.intersection(*(set(c["splits"]) for c in cells)) if cells else ()):
        files = [Path(d) / f"episodes_{split}.jsonl" for d in dirs]
        if not all(f.is_file() for f in files):
            continue
        seeds = [load_jsonl(f, redo_fix(f.parent), required=("episode_id",)) for f in files]
        index = {h: k for k, h in enumerate(sorted({house_of(r["episode_id"]) for recs in seeds for r in recs}))}
        houses = [np.array([index[house_of(r["episode_id"])] for r in recs], dtype=np.int64) for recs in seeds]
        rng = np.random.default_rng(0)
        counts = cluster_counts(len(index), n_boot, rng)
        for metric in cells[0]["splits"][split]:
            if not all(recs and all(isinstance(r.get(metric), (int, float)) for r in recs) for recs in seeds):
                continue  # a cell-level number (the episode count), not a mean of episodes
            reps = [cluster_means(h, [float(r[metric]) for r in recs], counts)
                    for h, recs in zip(houses, seeds)]
            out[f"{task}_{IL_LEARNER}_{split}_{metric}"] = list(interval(seed_means(reps, rng)))
    return out


THREAD_ENV = {"OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
"""The environment of the processes that run imitation cells side by side."""


@contextlib.contextmanager
def _imitation_runner(jobs: int):
    """A function that starts one imitation cell (:func:`_imitation`'s arguments) and returns its
    future: run at once in this process (``jobs`` <= 1), or in a pool of ``jobs`` spawned
    processes. Spawned, not forked: a forked child would inherit this process's renderer.
    The children start with one OpenMP and MKL thread (their environment): ``torch.set_num_threads``
    alone left MKL's OpenMP driver a second, spinning thread in each, and two cells side by side ran
    ~7x slower each than one alone."""
    from concurrent.futures import Future

    if jobs <= 1:
        def run_here(*args) -> Future:
            done: Future = Future()
            done.set_result(_imitation(*args))
            return done

        yield run_here
        return
    import multiprocessing
    import os
    from concurrent.futures import ProcessPoolExecutor

    saved = {k: os.environ.get(k) for k in THREAD_ENV}
    os.environ.update(THREAD_ENV)  # read by the children as they are spawned (on submit)
    try:
        with ProcessPoolExecutor(jobs, mp_context=multiprocessing.get_context("spawn")) as pool:
            yield lambda *args: pool.submit(_imitation, *args)
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def _add_over_seeds(metrics: dict, cells: list[dict[str, float]]) -> None:
    """Add each metric's mean over the cells (seeds) to ``metrics``, its standard error under
    :data:`SE_KEY` where there are several seeds."""
    for name in cells[0]:
        stats = mean_se([c[name] for c in cells])
        metrics[name] = stats["mean"]
        if stats["se"] == stats["se"]:  # NaN for one seed
            metrics.setdefault(SE_KEY, {})[name] = stats["se"]


def _imitation(submission, suite: Suite, task: str, seed: int, work: Path, cell_dir: Path,
               progress: bool) -> dict[str, float]:
    """One imitation cell: ``{<task>_bc_<split>_<metric>: value}``. The oracle's walks of the task's
    ``train`` episodes are rendered once into ``<work>/il_walks`` and shared by every submission.
    One torch thread, whether the cells run one by one or side by side (the same arithmetic)."""
    import torch

    from crl_bench.harness.imitation import run_il_cell
    from crl_bench.profiles import get_il_profile

    cfg = get_il_profile(suite.profile, task, IL_LEARNER, seed=seed, image_size=suite.input_size,
                         **dict(suite.il_overrides))
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        cell = run_il_cell(cfg, "submission", submission.path, cell_dir, submission.architecture, progress=progress,
                           walks_dir=work / "il_walks")
    finally:
        torch.set_num_threads(threads)
    return {f"{task}_{IL_LEARNER}_{split}_{m}": float(v) for split, ms in cell["splits"].items()
            for m, v in ms.items() if isinstance(v, (int, float))}


def _probe(submission, suite: Suite, work: Path, cell_dir: Path) -> dict[str, float]:
    from crl_bench.checkpoint import load_encoder
    from crl_bench.probes.cells import load_row, run_probe_cell
    from crl_bench.probes.report import row_intervals
    from crl_bench.probes.run import ensure_probe_data
    from crl_bench.probes.tasks import PRIMARY

    data_dir = work / f"probe_data_{suite.input_size}"

    def get_data(size: int):
        with exclusive(data_dir.with_name(data_dir.name + ".lock"), f"building the probe data in {data_dir}"):
            manifest, sets = ensure_probe_data(data_dir, size)
        return data_dir, manifest, sets

    cell = run_probe_cell(cell_dir, "submission", 0, str(submission.path), lambda: load_encoder(submission.path)[0],
                          get_data)
    intervals = {f"probe_{t}": list(lh) for t, lh in row_intervals(load_row(cell_dir)).items()}
    return ({f"probe_{t}": float(r["metrics"][PRIMARY[t]]) for t, r in cell["results"].items() if t in PRIMARY},
            intervals)
