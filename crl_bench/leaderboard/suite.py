"""The evaluation suites: fixed, versioned, the same numbers for the same encoder.

A suite names a profile, the frozen-encoder downstream tasks and their seeds (fixed test episodes,
``crl_bench.harness.downstream.run_cell``) and whether the linear probes run
(``crl_bench.probes``, on probe data rendered once per image size and shared). Its ``version``
changes whenever anything that moves a number changes, so rows of different versions are never
ranked together. Work happens in ``<work>/<sha256>/``, cell by cell: an interrupted ``submit``
resumes the finished cells.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from crl_bench.bootstrap import mean_se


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


SUITES = {
    "small": Suite("small", "small-v1", "small", ("objectnav", "imagenav"), (0, 1, 2), True, "probe_objects", 64),
    "smoke": Suite("smoke", "smoke-v2", "smoke", ("pointnav",), (0, 1), False, "pointnav_softspl", 64),
}
"""The suites by name (``small``: the CPU-scale board; ``smoke``: two PointNav cells, seconds each,
for tests: two, so that a resumed evaluation has a finished cell to keep and one to run)."""


def get_suite(name: str) -> Suite:
    """A suite by name; ValueError naming the valid ones."""
    if name not in SUITES:
        raise ValueError(f"unknown suite {name!r}; valid suites: {', '.join(SUITES)}")
    return SUITES[name]


CELL_FILE = "cell.json"
"""What a finished cell (downstream or probe) holds; its presence is what ``evaluate`` skips on."""


def cell_dirs(sha256: str, suite: Suite, work: str | Path) -> list[Path]:
    """The cell directories of the evaluation of the weights ``sha256`` on ``suite`` under ``work``,
    in the order ``evaluate`` runs them: ``<work>/<sha256>/<version>/<task>/seed<k>``, then ``probe``."""
    root = Path(work) / sha256 / suite.version
    dirs = [root / task / f"seed{s}" for task in suite.tasks for s in suite.seeds]
    return dirs + ([root / "probe"] if suite.probes else [])


def evaluate(submission, suite: Suite, work: str | Path, progress: bool = True) -> dict[str, float]:
    """Every metric of ``submission`` (a validated :class:`~crl_bench.leaderboard.validate.Submission`)
    on ``suite``: ``<task>_<metric>`` means over the seeds, ``probe_<task>`` probe primaries.

    Finished cells (see :func:`cell_dirs`) are read back, not run again; an unfinished downstream
    cell resumes from its training checkpoint. Says how many were finished before it starts."""
    from crl_bench.harness.downstream import run_cell
    from crl_bench.harness.evaluate import metric_keys
    from crl_bench.profiles import get_downstream_profile

    work = Path(work)
    cell_root = work / submission.sha256 / suite.version
    dirs = cell_dirs(submission.sha256, suite, work)
    finished = sum((d / CELL_FILE).is_file() for d in dirs)
    if finished:
        print(f"resuming the evaluation in {cell_root}: {finished} of {len(dirs)} cells finished", flush=True)
    todo = iter(dirs)  # in cell_dirs' order
    metrics: dict[str, float] = {}
    for task in suite.tasks:
        cfg = get_downstream_profile(suite.profile, task, method="submission", image_size=suite.input_size)
        cells = [run_cell(cfg.replace(seed=s), submission.path, next(todo), progress=progress) for s in suite.seeds]
        for m in metric_keys(task):
            metrics[f"{task}_{m}"] = mean_se([c[m] for c in cells])["mean"]
    if suite.probes:
        metrics.update(_probe(submission, suite, work, next(todo)))
    return metrics


def _probe(submission, suite: Suite, work: Path, cell_dir: Path) -> dict[str, float]:
    from crl_bench.checkpoint import load_encoder
    from crl_bench.probes.cells import run_probe_cell
    from crl_bench.probes.run import ensure_probe_data
    from crl_bench.probes.tasks import PRIMARY

    data_dir = work / f"probe_data_{suite.input_size}"

    def get_data(size: int):
        manifest, sets = ensure_probe_data(data_dir, size)
        return data_dir, manifest, sets

    cell = run_probe_cell(cell_dir, "submission", 0, str(submission.path), lambda: load_encoder(submission.path)[0],
                          get_data)
    return {f"probe_{t}": float(r["metrics"][PRIMARY[t]]) for t, r in cell["results"].items() if t in PRIMARY}
