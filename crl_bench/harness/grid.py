"""The grid ``crl-bench run`` runs, and the one interface its three kinds of cells share.

A :class:`Grid` holds what a user asked for (methods, tasks, learners, seeds, the profile and the
overrides of each config); :func:`crl_bench.harness.run.run` splits it into kinds of cells:

- ``rl``: frozen-encoder PPO agents, one cell per (method, task, seed)
  (:class:`crl_bench.harness.kinds.RLCells`, table :mod:`crl_bench.harness.tables`);
- ``imitation``: Seq2Seq agents trained by BC or DAgger, one cell per (method, task, learner, seed)
  (:class:`crl_bench.harness.kinds.ImitationCells`, table :mod:`crl_bench.harness.il_tables`);
- ``probe``: linear probes of frozen encoders, one cell per (method, pretraining seed) plus the
  random-init floor (:class:`crl_bench.harness.kinds.ProbeCells`, table
  :func:`crl_bench.probes.cells.write_probe_table`).

Each kind is a :class:`CellKind`: it lists its cells (:meth:`CellKind.cells`, lazily: a probe
floor's architecture is known once the method cells ran), each a :class:`Cell` that runs or skips
itself, and it writes its table (:meth:`CellKind.table`). Every kind gets its encoders the same
way, :meth:`Grid.encoder_dir`.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Protocol, runtime_checkable

from crl_bench.methods import method_class
from crl_bench.profiles import get_profile


@dataclass(frozen=True)
class Grid:
    """Everything ``crl-bench run`` was asked to run (the CLI's flags, one field each)."""

    methods: tuple[str, ...]
    """Encoders' methods (``all``: every registered one and scratch), and imitation controls."""
    tasks: tuple[str, ...]
    """Tasks (``all``: each learner's), ``probe`` for the probe cells."""
    profile: str = "small"
    """Scale profile of pretraining, downstream and imitation (``crl_bench.profiles``)."""
    seeds: int | None = None
    """Downstream / imitation seeds per cell (None: the profile's); not the probes'."""
    encoder: Path | None = None
    """One encoder checkpoint directory for a single method (else pretrained under ``out``)."""
    out: Path = Path("runs/run")
    """Run directory: ``cells/``, ``pretrain/``, the tables."""
    freeze: bool = True
    """Freeze the encoder of the RL cells (False: the freeze ablation, cells ``<method>-nofreeze``)."""
    weights: str | None = None
    """ImageNet weights file (method imagenet)."""
    progress: bool = True
    """Progress bars."""
    image_size: int | None = None
    """Override the profiles' image size (RL and imitation cells)."""
    pretrain_seeds: int = 1
    """Probe cells: pretraining seeds 0..N-1 per method."""
    probe_data: Path | None = None
    """Probe cells: the probe data directory (default ``<out>/probe_data``, built when missing)."""
    random_init_seeds: int = 3
    """Probe cells: seeds of the random-init floor."""
    videos: int = 0
    """RL cells: MP4s of the first N test episodes of each cell evaluated now."""
    n_boot: int = 1000
    """Probe table: bootstrap replicates of its intervals."""
    wandb: bool = False
    """Log pretraining and every cell's training to wandb (offline by default)."""
    learners: tuple[str, ...] = ("rl",)
    """``rl`` (PPO cells) and/or ``bc``, ``dagger`` (imitation cells)."""
    pretrain_overrides: dict = field(default_factory=dict)
    """Pretraining config fields set for every pretraining run (``--pretrain.FIELD``)."""
    downstream_overrides: dict = field(default_factory=dict)
    """Downstream config fields set for every RL cell (``--downstream.FIELD``)."""
    il_overrides: dict = field(default_factory=dict)
    """Imitation config fields set for every imitation cell (``--il.FIELD``)."""
    il_walks: Path | None = None
    """Imitation cells' shared cache of the oracle's walks (default ``<out>/il_walks``)."""

    def __post_init__(self):
        for name in ("methods", "tasks", "learners"):  # lists from the CLI, ``"all"`` from a caller
            value = getattr(self, name)
            object.__setattr__(self, name, (value,) if isinstance(value, str) else tuple(value))
        for name in ("out", "encoder", "probe_data", "il_walks"):
            if getattr(self, name) is not None:
                object.__setattr__(self, name, Path(getattr(self, name)))
        for name in ("pretrain_overrides", "downstream_overrides", "il_overrides"):
            object.__setattr__(self, name, dict(getattr(self, name) or {}))

    def pretrain_dir(self, method: str, seed: int = 0) -> Path:
        """Where the grid keeps the pretraining run of a method and pretraining seed."""
        return self.out / "pretrain" / (f"{method}-{self.profile}" + (f"-s{seed}" if seed else ""))

    def encoder_dir(self, method: str, seed: int = 0) -> Path | None:
        """The encoder checkpoint directory a method's cells load (None for scratch): ``encoder``,
        else the finished pretraining run of ``seed`` under ``out/pretrain`` (pretrained there,
        resuming, when missing, with :attr:`pretrain_overrides`)."""
        if method == "scratch":
            return None
        if self.encoder is not None:
            return self.encoder
        method_class(method)
        from crl_bench.pretrain import run_pretraining

        run_dir = self.pretrain_dir(method, seed)
        if not (run_dir / "encoder" / "manifest.json").exists():
            overrides = {"wandb": self.wandb, **self.pretrain_overrides}
            cfg = get_profile(self.profile, method=method, seed=seed, **overrides)
            run_pretraining(cfg, run_dir, resume=True, weights=self.weights, progress=self.progress)
        return run_dir / "encoder"


@dataclass
class Cell:
    """One cell of a grid: its directory, and how to run it (skipped when finished)."""

    dir: Path
    run: Callable[[bool], dict | None]
    """``run(wait)``: the cell's result; with ``wait=False`` None when another process holds the cell
    (come back to it at the end)."""


@runtime_checkable
class CellKind(Protocol):
    """A kind of cell (RL, imitation, probe): its cells in a grid, and its table."""

    name: str

    def cells(self, grid: Grid) -> Iterator[Cell]:
        """The grid's cells of this kind, in the order they run."""

    def table(self, grid: Grid) -> str:
        """Write this kind's table files under ``grid.out`` (rank 0 only) and return its Markdown."""
