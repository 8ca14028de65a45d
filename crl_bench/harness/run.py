"""``crl-bench run``: encoders -> frozen downstream agents over seeds -> the paper's table.

For each method: get the encoder (``--encoder DIR``; else a finished pretraining run of the same
profile under ``<out>/pretrain/<method>-<profile>``; else pretrain one there, resuming if it was
interrupted); ``scratch`` trains its encoder end to end. For each task and seed: run the cell
(:func:`crl_bench.harness.downstream.run_cell`, skipped if finished). Then write the table.

The task ``probe`` (the paper's Table 3, :mod:`crl_bench.probes`) varies the *pretraining* seed
instead: its cells are ``cells/<method>/probe/seed<k>/`` with ``k`` in ``0..pretrain_seeds-1``, the
encoder of seed 0 the one the downstream cells use (``pretrain/<method>-<profile>``), that of
seed ``k > 0`` pretrained into ``pretrain/<method>-<profile>-s<k>``; ``cells/random-init/probe/seed<s>/``
hold the random-init floor (frozen fresh encoders of the same architecture); the probe table goes
to ``<out>/probe_results.{md,csv,json}``. ``scratch`` has no encoder to probe and is skipped there.
"""

from __future__ import annotations

from pathlib import Path

from crl_bench.harness.downstream import downstream_tasks, run_cell
from crl_bench.harness.tables import find_cells, markdown_table, write_tables
from crl_bench.methods import METHODS, method_class
from crl_bench.probes.cells import PROBE_TASK
from crl_bench.profiles import get_downstream_profile, get_profile
from crl_bench.rl import distributed


def downstream_methods() -> tuple[str, ...]:
    """The methods whose encoders a downstream cell can train on (every registered one), and scratch."""
    return (*METHODS, "scratch")


def run_tasks() -> tuple[str, ...]:
    """What ``--task`` takes (``all``: the downstream tasks; name ``probe`` to add the probes)."""
    return downstream_tasks() + (PROBE_TASK,)


LEARNERS = ("rl", "bc", "dagger")
"""What ``--learner`` takes: ``rl`` (PPO, the downstream cells), or an imitation learner."""
TASK_ALIASES = {"instruction": "instructionnav"}
"""Short task names ``--task`` also takes."""


def expand(names: list[str], valid: tuple[str, ...], what: str, all_means: tuple[str, ...] | None = None) -> list[str]:
    """``all`` -> every valid name (or ``all_means``); otherwise check each name (ValueError naming the valid ones)."""
    if names == ["all"] or names == "all":
        return list(all_means or valid)
    for n in names:
        if n not in valid:
            raise ValueError(f"unknown {what} {n!r}; valid {what}s: {', '.join(valid)} (or all)")
    return list(names)


def pretrain_dir(method: str, profile: str, out: Path, seed: int = 0) -> Path:
    """Where ``run`` keeps the pretraining run of a method and pretraining seed."""
    return Path(out) / "pretrain" / (f"{method}-{profile}" + (f"-s{seed}" if seed else ""))


def resolve_encoder(method: str, profile: str, out: Path, encoder: Path | None, weights: str | None,
                    progress: bool, seed: int = 0, wandb: bool = False,
                    overrides: dict | None = None) -> Path | None:
    """The encoder checkpoint directory a method's downstream agents (or probes) load (None for scratch):
    ``encoder``, else the finished run of ``seed`` under ``out/pretrain`` (pretrained there when missing,
    with the pretraining config ``overrides``)."""
    if method == "scratch":
        return None
    if encoder is not None:
        return Path(encoder)
    method_class(method)
    from crl_bench.pretrain import run_pretraining

    run_dir = pretrain_dir(method, profile, out, seed)
    if not (run_dir / "encoder" / "manifest.json").exists():
        cfg = get_profile(profile, method=method, seed=seed, **{"wandb": wandb, **(overrides or {})})
        run_pretraining(cfg, run_dir, resume=True,
                        weights=weights, progress=progress)
    return run_dir / "encoder"


def split_tasks(tasks: list[str], learners: list[str]) -> tuple[list[str], list[str], bool]:
    """(RL tasks, imitation tasks, whether to probe) of ``--task`` and ``--learner`` (aliases
    resolved; ``all``: each learner's tasks); named errors for a task a learner cannot train."""
    from crl_bench.il.config import IL_TASKS

    for learner in learners:
        if learner not in LEARNERS:
            raise ValueError(f"unknown learner {learner!r}; valid learners: {', '.join(LEARNERS)}")
    il = [learner for learner in learners if learner != "rl"]
    if tasks == ["all"] or tasks == "all":
        return (list(downstream_tasks()) if "rl" in learners else []), (list(IL_TASKS) if il else []), False
    names = [TASK_ALIASES.get(t, t) for t in tasks]
    expand([n for n in names if n not in IL_TASKS], run_tasks(), "task")
    probing = PROBE_TASK in names
    names = [n for n in names if n != PROBE_TASK]
    if "rl" in learners:
        for n in names:
            if n not in downstream_tasks():
                raise ValueError(f"the {n} task is learnt by imitation (its instruction goal has no RL agent): "
                                 "use --learner bc or --learner dagger")
    for n in names if il else ():
        if n not in IL_TASKS:
            raise ValueError(f"--learner {il[0]} trains on {', '.join(IL_TASKS)}, not {n}: use --learner rl there")
    return (names if "rl" in learners else []), (names if il else []), probing


def run(methods: list[str], tasks: list[str], profile: str = "small", seeds: int | None = None,
        encoder: Path | None = None, out: Path = Path("runs/run"), freeze: bool = True,
        weights: str | None = None, progress: bool = True, image_size: int | None = None,
        pretrain_seeds: int = 1, probe_data: Path | None = None, random_init_seeds: int = 3, videos: int = 0,
        n_boot: int = 1000, wandb: bool = False, pretrain_overrides: dict | None = None,
        downstream_overrides: dict | None = None, learners: tuple[str, ...] = ("rl",),
        il_overrides: dict | None = None, il_walks: Path | None = None) -> str:
    """Run the grid of (method, task, seed) cells, skipping finished ones; return the Markdown table(s).

    ``pretrain_seeds``, ``probe_data`` (default ``<out>/probe_data``, built at the encoders' input
    size when missing), ``random_init_seeds`` and ``n_boot`` concern the ``probe`` task only; ``seeds``
    (downstream seeds) does not concern it. ``videos``: MP4s of the first N test episodes of each
    downstream cell evaluated now (:func:`crl_bench.harness.downstream.run_cell`). ``wandb``: log
    pretraining and every cell's training to wandb (offline by default; one wandb run per directory).
    ``pretrain_overrides`` / ``downstream_overrides``: config fields set for every pretraining run /
    downstream cell (``crl-bench run --pretrain.FIELD`` / ``--downstream.FIELD``). ``learners``:
    ``rl`` (the downstream PPO cells) and/or ``bc``, ``dagger`` (imitation cells of InstructionNav,
    ObjectNav, ImageNav: :func:`run_imitation`, their table ``il_results.*``); ``il_overrides``:
    imitation config fields (``--il.FIELD``); ``il_walks``: the imitation cells' shared cache of
    the oracle's walks (default ``<out>/il_walks``).
    """
    from crl_bench.harness.imitation import IL_CONTROLS

    learners = list(learners)
    methods = expand(methods, downstream_methods() + IL_CONTROLS, "method", all_means=downstream_methods())
    downstream, il_tasks, probing = split_tasks(tasks, learners)
    if downstream or probing:
        controls = [m for m in methods if m in IL_CONTROLS]
        if controls:
            what = "is an imitation-learning control" if len(controls) == 1 else "are imitation-learning controls"
            raise ValueError(f"{', '.join(controls)} {what}: run it with --learner bc or dagger on instructionnav, "
                             "objectnav or imagenav")
    out = Path(out)
    if encoder is not None and len([m for m in methods if m not in IL_CONTROLS]) != 1:
        raise ValueError("--encoder gives one encoder: run it with a single --method")
    if probing:
        if pretrain_seeds < 1:
            raise ValueError("--pretrain-seeds must be at least 1")
        if encoder is not None and pretrain_seeds != 1:
            raise ValueError("--encoder gives one encoder: probe it with --pretrain-seeds 1")
        if not downstream and seeds is not None:
            raise ValueError("--seeds counts downstream seeds; the probe task varies the pretraining seed: "
                             "use --pretrain-seeds N")
        if methods == ["scratch"]:
            raise ValueError("scratch has no pretrained encoder to probe; name a pretraining method")
    for method in methods:
        if method in IL_CONTROLS:
            continue
        if downstream:
            enc_dir = resolve_encoder(method, profile, out, encoder, weights, progress, wandb=wandb,
                                      overrides=pretrain_overrides)
        for task in downstream:
            overrides = {"freeze_encoder": freeze, "wandb": wandb, **(downstream_overrides or {}), "method": method}
            if image_size is not None:
                overrides["image_size"] = image_size
            cfg = get_downstream_profile(profile, task, **overrides)
            tag = method if freeze or method == "scratch" else f"{method}-nofreeze"
            for seed in range(seeds if seeds is not None else cfg.seeds):
                run_cell(cfg.replace(seed=seed), enc_dir, out / "cells" / tag / task / f"seed{seed}",
                         progress=progress, videos=videos)
    tables = []
    if downstream:
        cells = [c for c in find_cells([out / "cells"]) if c["method"] in methods and c["task"] in downstream]
        if distributed.context().is_main:
            write_tables(cells, out)
        tables.append(markdown_table(cells))
    if il_tasks:
        tables.append(run_imitation(methods, il_tasks,
                                    [learner for learner in learners if learner != "rl"], profile, seeds, encoder,
                                    out, weights, progress, image_size, wandb, pretrain_overrides, il_overrides,
                                    il_walks))
    if probing:
        tables.append(run_probes([m for m in methods if m != "scratch"], profile, out, encoder, weights, progress,
                                 pretrain_seeds, probe_data, random_init_seeds, n_boot, wandb, pretrain_overrides))
    return "\n\n".join(tables)


def run_probes(methods: list[str], profile: str, out: Path, encoder: Path | None, weights: str | None,
               progress: bool, pretrain_seeds: int, probe_data: Path | None, random_init_seeds: int,
               n_boot: int, wandb: bool = False, pretrain_overrides: dict | None = None) -> str:
    """The probe cells of every (method, pretraining seed), the random-init floor, the probe table."""
    from crl_bench.checkpoint import load_encoder
    from crl_bench.probes.cells import cell_done, run_probe_cell, write_probe_table
    from crl_bench.probes.report import FLOOR
    from crl_bench.probes.run import ensure_probe_data, random_init_encoder

    data_dir = Path(probe_data) if probe_data is not None else out / "probe_data"
    cache: dict = {}

    def get_data(size: int):
        if "sets" not in cache:
            cache["manifest"], cache["sets"] = ensure_probe_data(data_dir, size)
        return data_dir, cache["manifest"], cache["sets"]

    kinds = set()
    for method in methods:
        for k in range(pretrain_seeds):
            cell_dir = out / "cells" / method / PROBE_TASK / f"seed{k}"
            done = cell_done(cell_dir)
            if done is None:
                enc_dir = resolve_encoder(method, profile, out, encoder, weights, progress, seed=k, wandb=wandb,
                                          overrides=pretrain_overrides)
                done = run_probe_cell(cell_dir, method, k, str(enc_dir), lambda d=enc_dir: load_encoder(d)[0],
                                      get_data)
            kinds.add((done["architecture"], done["input_size"]))
    if len(kinds) != 1:
        raise ValueError(f"the probe task compares encoders of one architecture and input size, got {sorted(kinds)}; "
                         "probe mixed encoders with `crl-bench probe --encoders ...`")
    arch, size = kinds.pop()
    for s in range(random_init_seeds):
        cell_dir = out / "cells" / FLOOR / PROBE_TASK / f"seed{s}"
        done = run_probe_cell(cell_dir, FLOOR, s, f"{arch} random init, seed {s}",
                              lambda s=s: random_init_encoder(arch, size, s), get_data)
        if (done["architecture"], done["input_size"]) != (arch, size):
            raise ValueError(f"{cell_dir} holds a random-init {done['architecture']} encoder at {done['input_size']} "
                             f"px, this run probes {arch} at {size} px: use another --out")
    wanted = set(methods) | {FLOOR}
    cells = [c for c in find_cells([out / "cells"], probe=True) if c["method"] in wanted
             and (c["method"] != FLOOR or c["seed"] < random_init_seeds)
             and (c["method"] == FLOOR or c["seed"] < pretrain_seeds)]
    if not distributed.context().is_main:
        return ""
    return write_probe_table(cells, out, n_boot=n_boot)["markdown"]


def run_imitation(methods: list[str], tasks: list[str], learners: list[str], profile: str, seeds: int | None,
                  encoder: Path | None, out: Path, weights: str | None, progress: bool, image_size: int | None,
                  wandb: bool = False, pretrain_overrides: dict | None = None,
                  il_overrides: dict | None = None, il_walks: Path | None = None) -> str:
    """The imitation cells of every (method, task, learner, seed) (:mod:`crl_bench.harness.imitation`;
    ``random-agent``: one cell per (task, seed)), skipping finished ones; writes ``il_results.*``
    and returns its Markdown. The oracle's walks of the train episodes are cached once for all cells
    in ``il_walks`` (default ``<out>/il_walks``; :mod:`crl_bench.il.walks`)."""
    import os

    from crl_bench.harness.il_tables import il_markdown, write_il_tables
    from crl_bench.harness.imitation import IL_CONTROLS, RANDOM_AGENT, cell_dir_of, run_il_cell
    from crl_bench.profiles import get_il_profile

    if int(os.environ.get("WORLD_SIZE", "1")) > 1:
        raise ValueError("imitation cells run in one process (their features are cached on one CPU): start "
                         "crl-bench run --learner bc/dagger without torchrun")
    overrides = {**(il_overrides or {}), **({"image_size": image_size} if image_size is not None else {})}
    architecture = get_profile(profile).encoder
    walks_dir = Path(il_walks) if il_walks is not None else out / "il_walks"
    wanted, busy = set(), []
    for method in methods:
        enc_dir = None if method in IL_CONTROLS else resolve_encoder(
            method, profile, out, encoder, weights, progress, wandb=wandb, overrides=pretrain_overrides)
        for task in tasks:
            for learner in learners[:1] if method == RANDOM_AGENT else learners:
                cfg = get_il_profile(profile, task, learner, **overrides)
                for seed in range(seeds if seeds is not None else cfg.seeds):
                    cell_dir = cell_dir_of(out, method, task, learner, seed)
                    cell = (cfg.replace(seed=seed), method, enc_dir, cell_dir, architecture, progress, walks_dir)
                    if run_il_cell(*cell, wait=False) is None:  # another process is on it: come back at the end
                        print(f"{cell_dir} is being worked on by another process; doing the next cells first",
                              flush=True)
                        busy.append(cell)
                    wanted.add(cell_dir.resolve())
    for cell in busy:  # wait for the cells other processes held
        run_il_cell(*cell, wait=True)
    cells = [c for c in find_cells([out / "cells"], il=True) if Path(c["_dir"]).resolve() in wanted]
    if distributed.context().is_main:
        write_il_tables(cells, out)
    return il_markdown(cells)
