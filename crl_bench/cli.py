"""The ``crl-bench`` command line (tyro subcommands)."""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Annotated, Literal

import tyro

from crl_bench.config_flags import bool_flags, expand_bool_flags, flags_class, set_fields
from crl_bench.files import NamedError
from crl_bench.inspect_commands import doctor, episodes, evaluate, scene
from crl_bench.leaderboard.commands import leaderboard
from crl_bench.profiles import DownstreamConfig, ILConfig, PretrainConfig

PretrainFlags = flags_class(PretrainConfig)
"""Every :class:`PretrainConfig` field as a ``crl-bench pretrain`` flag (unset: the profile's value)."""
PRETRAIN_FLAGS = PretrainFlags()
GridPretrainFlags = flags_class(PretrainConfig, exclude=("method", "seed"))
"""The pretraining fields ``crl-bench run`` takes as ``--pretrain.FIELD`` (method, seed: the grid's)."""
GridDownstreamFlags = flags_class(DownstreamConfig, exclude=("method", "task", "seed"))
"""The downstream fields ``crl-bench run`` takes as ``--downstream.FIELD`` (method, task, seed: the grid's)."""
GridILFlags = flags_class(ILConfig, exclude=("learner", "task", "seed"))
"""The imitation fields ``crl-bench run`` takes as ``--il.FIELD`` (learner, task, seed: the grid's)."""
GRID_PRETRAIN_FLAGS, GRID_DOWNSTREAM_FLAGS, GRID_IL_FLAGS = GridPretrainFlags(), GridDownstreamFlags(), GridILFlags()
BOOL_FLAGS = {"pretrain": bool_flags(PretrainFlags),
              "run": bool_flags(GridPretrainFlags, "pretrain") | bool_flags(GridDownstreamFlags, "downstream")}
"""Per subcommand, its optional bool config flags (given as switches: ``--wandb``, ``--no-wandb``)."""


def pretrain(profile: Literal["smoke", "small", "medium", "paper"] = "small", out: Path | None = None,
             resume: bool = False, weights: str | None = None, set: tuple[str, ...] = (),
             config: Annotated[PretrainFlags, tyro.conf.arg(name="")] = PRETRAIN_FLAGS) -> int:
    """Pretrain an encoder by exploration (or load one) and write it in the common checkpoint format.

    Every field of the profile's ``PretrainConfig`` is a flag (``--method rnd --seed 1 --min-steps-per-house
    0``; ``--help`` lists them with their docstrings); unset ones keep the profile's value.

        profile: smoke (seconds), small (a 2-core CPU), medium (small x2 frames), paper (GPUs).
        profile: smoke (seconds), small (a 2-core CPU), paper (GPUs).
        out: run directory (default runs/pretrain/<method>-<profile>-s<seed>).
        resume: continue a killed run from its last checkpoint.
        weights: ImageNet weights file (method imagenet).
        set: FIELD=VALUE overrides of config fields, as the flags (``--set min_steps_per_house=0``).
        config: the config fields (flags without a prefix).
    """
    from crl_bench.methods import method_class
    from crl_bench.pretrain import run_pretraining
    from crl_bench.profiles import get_profile, parse_overrides

    overrides = set_fields(config)
    overrides.update(parse_overrides(PretrainConfig, set))
    cfg = get_profile(profile, **overrides)
    method_class(cfg.method)  # a named error before anything starts
    out = out or Path("runs/pretrain") / f"{cfg.method}-{profile}-s{cfg.seed}"
    summary = run_pretraining(cfg, out, resume=resume, weights=weights)
    from crl_bench.rl.distributed import context

    if context().is_main:  # under torchrun, rank 0 reports
        print(json.dumps(summary, indent=2))
    return 0


def plot_pretrain(runs: list[Path], out: Path = Path("runs/exploration.png"), diagnostics: bool = False) -> int:
    """Plot tiles explored per episode and the contrastive loss over pretraining, one line per run.

    Args:
        runs: pretraining run directories.
        out: PNG to write.
        diagnostics: also write OUT_diagnostics.png (every diagnostic, a line per method: mean and
            standard error over its runs) and OUT_summary.{md,json} (the last 20% of training).
    """
    from crl_bench.plots import exploration_summary, plot_diagnostics, plot_exploration

    print(f"wrote {plot_exploration(runs, out)}")
    if diagnostics:
        stem = out.with_suffix("")
        print(f"wrote {plot_diagnostics(runs, stem.with_name(stem.name + '_diagnostics.png'))}")
        text, numbers = exploration_summary(runs)
        stem.with_name(stem.name + "_summary.md").write_text(text)
        stem.with_name(stem.name + "_summary.json").write_text(json.dumps(numbers, indent=2))
        print(text)
    return 0


def run(method: list[str] = ["crl"], task: list[str] = ["objectnav"],  # noqa: B006
        profile: Literal["smoke", "small", "paper"] = "small", seeds: int | None = None,
        encoder: Path | None = None, out: Path = Path("runs/run"), no_freeze: bool = False,
        weights: str | None = None, image_size: int | None = None, pretrain_seeds: int = 1,
        probe_data: Path | None = None, video: int = 0, wandb: bool = False,
        learner: list[Literal["rl", "bc", "dagger"]] = ["rl"],  # noqa: B006
        il_walks: Path | None = None,
        pretrain_config: Annotated[GridPretrainFlags, tyro.conf.arg(name="pretrain")] = GRID_PRETRAIN_FLAGS,
        downstream_config: Annotated[GridDownstreamFlags, tyro.conf.arg(name="downstream")] = GRID_DOWNSTREAM_FLAGS,
        il_config: Annotated[GridILFlags, tyro.conf.arg(name="il")] = GRID_IL_FLAGS,
        ) -> int:
    """Pretrain (or reuse) encoders, train frozen-encoder agents over seeds, print the paper's table.

    With ``--task probe`` (the paper's Table 3) each method's encoders are probed instead of trained
    on: one probe cell per *pretraining* seed (``--pretrain-seeds``; ``--seeds`` counts downstream
    seeds and does not apply), plus a random-init floor, into ``probe_results.{md,csv,json}``.

    With ``--learner bc`` and/or ``dagger`` (the paper's Table 2) the agents are VLN-CE's Seq2Seq
    trained by imitation of the oracle on frozen features, on instructionnav (alias instruction),
    objectnav or imagenav: cells ``cells/<method>/<task>-<learner>/seed<k>/`` (resumed when killed,
    skipped when finished), evaluated on val_seen and val_unseen (instructionnav; else the downstream
    eval split), the table in ``il_results.{md,csv,json}``. Controls, as methods: ``random-init``
    (a frozen fresh encoder), ``blind`` (visual features zeroed), ``random-agent`` (random actions,
    ``cells/random-agent/<task>/seed<k>/``); every trained instructionnav cell but blind is also
    evaluated with shuffled instructions (each episode gets another's), the row ``<method> (shuffled)``.
    ``crl-bench run --method crl random random-init blind random-agent --task instruction --learner bc dagger``.

    Args:
        method: pretraining methods (crl, random, counts, rnd, atc, imagenet, pointnav), scratch, or all;
            with an imitation learner also random-init, blind, random-agent (all: not the controls).
        task: imagenav, objectnav, pointnav, explore, probe, or all (the four downstream tasks; with
            --learner bc/dagger: instructionnav, objectnav, imagenav); instructionnav (alias instruction)
            needs --learner bc or dagger.
        profile: smoke, small (a 2-core CPU), paper (GPUs).
        seeds: downstream seeds per cell (default: the profile's); the encoder is pretraining seed 0's.
        encoder: any encoder checkpoint directory in the common format (with a single method).
        out: run directory: cells/, pretrain/, results.{md,csv,json}, training_curves.png, probe_results.*.
        no_freeze: train the encoder too (the paper's freeze ablation).
        weights: ImageNet weights file for method imagenet.
        image_size: override the profile's image size.
        pretrain_seeds: task probe: pretraining seeds 0..N-1 per method, each its own encoder and
            cell cells/<method>/probe/seed<k> (seed 0: pretrain/<method>-<profile>, the downstream
            cells' encoder; seed k > 0: pretrain/<method>-<profile>-s<k>, pretrained when missing).
        probe_data: task probe: probe data directory (default <out>/probe_data, built with
            crl-bench probe-data's defaults at the encoders' input size when missing).
        video: MP4s of the first N test episodes of each cell evaluated now, in
            cells/<method>/<task>/seed<k>/videos/ (the agent's view beside the map, path, goal, metrics).
        wandb: also log pretraining and each cell's training to wandb (offline unless WANDB_MODE is
            set; ``pip install 'crl-bench[wandb]'``); ``--resume``d directories continue their wandb run.
        pretrain_config: any pretraining config field, ``--pretrain.FIELD`` (``--help`` lists them).
        downstream_config: any downstream config field, ``--downstream.FIELD`` (``--help`` lists them).
        learner: rl (PPO, the default), bc (behaviour cloning), dagger; one or more.
        il_config: any imitation config field, ``--il.FIELD`` (``--help`` lists them).
        il_walks: the imitation cells' shared cache of the oracle's walks of the train episodes
            (rendered once, encoded by each cell; default <out>/il_walks).
    """
    from crl_bench.harness.run import Grid, plan
    from crl_bench.harness.run import run as run_grid
    from crl_bench.rl.distributed import context

    grid = Grid(method, task, profile, seeds, encoder, out, freeze=not no_freeze, weights=weights,
                image_size=image_size, pretrain_seeds=pretrain_seeds, probe_data=probe_data, videos=video,
                wandb=wandb, learners=tuple(learner), pretrain_overrides=set_fields(pretrain_config),
                downstream_overrides=set_fields(downstream_config), il_overrides=set_fields(il_config),
                il_walks=il_walks)
    table = run_grid(grid)
    if context().is_main:  # under torchrun, rank 0 reports
        print(table)
        rl = next((kind for kind in plan(grid) if kind.name == "rl"), None)
        if profile == "small" and rl is not None:
            from crl_bench.harness.references import WHAT_IT_SHOWS, reference_table
            from crl_bench.harness.tables import find_cells

            refs = reference_table(rl.tasks, {t: rl.config(grid, rl.methods[0], t) for t in rl.tasks},
                                   mine=find_cells([out]) if out.is_dir() else [])
            if refs:
                print(f"\n{refs}")
            if set(rl.tasks) & {"objectnav", "imagenav"}:
                print(f"\n{WHAT_IT_SHOWS}")
        wrote = ((["results.md", "results.csv", "results.json", "training_curves.png"]
                  if "rl" in learner and any(t != "probe" for t in task) else [])
                 + (["il_results.{md,csv,json}"] if set(learner) - {"rl"} and any(t != "probe" for t in task) else [])
                 + (["probe_results.{md,csv,json}"] if "probe" in task else []))
        print(f"\nwrote {', '.join(str(out / w) for w in wrote)}")
    return 0


def table(runs: list[Path], out: Path | None = None, bootstrap: int = 1000) -> int:
    """Aggregate the cells of any runs into the paper's Table 1 (Markdown and CSV) and, when there
    are imitation cells, Table 2 (``il_results.*``), and when there are probe cells, the probe table (Table 3).

    Args:
        runs: run directories (searched for finished cells).
        out: also write results.{md,csv,json} and training_curves.png (probe cells:
            probe_results.{md,csv,json}) here.
        bootstrap: bootstrap replicates of the 95% intervals of the gaps (Table 1: to scratch, else the
            first method; probes: to random-init).
    """
    from crl_bench.harness.tables import bootstrap_gaps, csv_table, find_cells, markdown_table, write_tables

    cells, probes, il_cells = find_cells(runs), find_cells(runs, probe=True), find_cells(runs, il=True)
    if not cells and not probes and not il_cells:
        raise ValueError(f"no finished downstream, imitation or probe cells under {', '.join(map(str, runs))}")
    if il_cells:
        from crl_bench.harness.il_tables import il_markdown, write_il_tables

        print(il_markdown(il_cells))
        print()
        if out is not None:
            write_il_tables(il_cells, out)
    if cells:
        gaps = bootstrap_gaps(cells, n_boot=bootstrap)
        print(markdown_table(cells, gaps))
        print()
        print(csv_table(cells, gaps))
        if out is not None:
            write_tables(cells, out, n_boot=bootstrap)
    if probes:
        import tempfile

        from crl_bench.probes.cells import write_probe_table

        with tempfile.TemporaryDirectory() as tmp:
            print(write_probe_table(probes, out if out is not None else tmp, n_boot=bootstrap)["markdown"])
    return 0


def plot(runs: list[Path], out: Path = Path("runs/training_curves.png")) -> int:
    """Draw the downstream training curves (SoftSPL over frames) of several methods on one figure.

    Args:
        runs: run directories (searched for finished cells).
        out: PNG to write.
    """
    from crl_bench.harness.tables import find_cells, plot_curves

    print(f"wrote {plot_curves(find_cells(runs), out)}")
    return 0


def probe(encoders: list[Path] = [], out: Path = Path("runs/probe"),  # noqa: B006
          data_dir: Path = Path("runs/probe_data"), image_folder: Path | None = None, random_init_seeds: int = 3,
          seed: int = 0, bootstrap: int = 1000, no_grids: bool = False) -> int:
    """Linear probes on frozen encoders (room type, objects, free space, same place; the paper's Table 3).

    Args:
        encoders: encoder checkpoint directories (or run directories holding encoder/).
        out: output directory: probe_results.{md,csv,json}, nn_grids/*.png.
        data_dir: probe data (built there at the encoders' input size when missing).
        image_folder: also probe a folder of photos in class subfolders (ROOT/<class>/<image>).
        random_init_seeds: frozen random-init encoders per architecture (the floor; 0: none).
        seed: seed of the probes, the image-folder split, the grids' queries and the bootstrap.
        bootstrap: bootstrap replicates of the 95% intervals of the gaps to random-init.
        no_grids: skip the nearest-neighbour grids.
    """
    from crl_bench.probes.run import run_probe

    res = run_probe(encoders, out, data_dir, image_folder, random_init_seeds, seed, bootstrap, not no_grids)
    print(res["markdown"])
    print(f"\nwrote {', '.join(str(p) for p in res['paths'].values())}")
    return 0


def probe_data(out: Path = Path("runs/probe_data"), image_size: int = 64, seed: int = 0, val_houses: int = 25,
               test_houses: int = 50, room_per_class: int = 500, free_per_bin: int = 400, anchors: int = 12) -> int:
    """Render the probe data sets (frames of held-out houses with simulator labels) into a directory.

    Args:
        out: data directory (room.npz, free.npz, place.npz, manifest.json).
        image_size: frame side in pixels (the encoders' input size).
        seed: seed of every pose.
        val_houses: val houses 0..N-1 (fitting and early stopping; at most 25).
        test_houses: test houses 0..N-1 (reported numbers; at most 50).
        room_per_class: room-type frames per room type and split.
        free_per_bin: free-space frames per bin and split.
        anchors: same-place queries per test house.
    """
    from crl_bench.probes.data import ProbeDataConfig, build_probe_data
    from crl_bench.probes.run import describe_data

    cfg = ProbeDataConfig(image_size=image_size, seed=seed, val_houses=tuple(range(val_houses)),
                          test_houses=tuple(range(test_houses)), room_per_class=room_per_class,
                          free_per_bin=free_per_bin, anchors=anchors, distractors=anchors)
    manifest = build_probe_data(out, cfg)
    print(describe_data(out))
    print(f"built in {manifest['build_seconds']} s")
    return 0


def export_onnx(encoder: Path, out: Path, opset: int = 17) -> int:
    """Export an encoder checkpoint (safetensors + manifest) as one ONNX file the leaderboard takes.

    Args:
        encoder: the encoder directory (or a run directory holding encoder/).
        out: the ONNX file to write.
        opset: the ONNX opset (GroupNorm needs 17-20 for onnxruntime).
    """
    from crl_bench.checkpoint import load_encoder
    from crl_bench.models.onnx_encoder import export_onnx as export

    src = encoder / "encoder" if (encoder / "encoder" / "manifest.json").is_file() else encoder
    enc, manifest = load_encoder(src)
    if manifest["architecture"] == "onnx":
        raise ValueError(f"{encoder} is already an ONNX file")
    path = export(enc, out, int(manifest["input_size"]), opset=opset)
    print(f"wrote {path} ({manifest['architecture']}, {manifest['input_size']} px, opset {opset}): "
          f"python leaderboard/submit.py check {path}")
    return 0


COMMANDS = {
    "doctor": doctor, "scene": scene, "episodes": episodes, "evaluate": evaluate,
    "pretrain": pretrain, "plot-pretrain": plot_pretrain, "run": run, "table": table, "plot": plot,
    "probe": probe, "probe-data": probe_data, "leaderboard": leaderboard, "export-onnx": export_onnx,
}


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``crl-bench`` console script."""
    try:
        argv = list(sys.argv[1:] if argv is None else argv)
        if argv and argv[0] in BOOL_FLAGS:
            argv = expand_bool_flags(argv, BOOL_FLAGS[argv[0]])
        rc = tyro.extras.subcommand_cli_from_dict(COMMANDS, args=argv)
    except (ValueError, FileNotFoundError) as e:  # bad input: a clear message, no traceback
        print(f"crl-bench: error: {e}", file=sys.stderr)
        return 2
    except NamedError as e:  # a failure the message explains (disk full, env workers dead): no traceback either
        print(f"crl-bench: error: {e}", file=sys.stderr)
        return 1
    return int(rc or 0)


if __name__ == "__main__":
    sys.exit(main())
