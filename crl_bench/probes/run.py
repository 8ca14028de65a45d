"""``crl-bench probe``: probe encoder checkpoints and a random-init floor, write the tables and grids.

An encoder argument is a directory in the common checkpoint format (``encoder.safetensors`` +
``manifest.json``, :mod:`crl_bench.checkpoint`) or a run directory holding one under ``encoder/``
(pretraining runs; the ``pointnav`` method's policy encoder is exported the same way). Rows are
the manifests' ``method`` (seed: ``config.seed``); ``random-init`` rows are frozen encoders of
the same architecture and input size, freshly initialised with seeds 0, 1, ...
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import torch

from crl_bench.checkpoint import MANIFEST_FILE, load_encoder
from crl_bench.models.encoders import make_encoder
from crl_bench.probes.data import ProbeDataConfig, build_probe_data, load_probe_data
from crl_bench.probes.grids import neighbour_grid
from crl_bench.probes.imagefolder import load_image_folder
from crl_bench.probes.linear import LinearProbeConfig
from crl_bench.probes.report import FLOOR, ProbeRow, bootstrap_gaps, markdown_table, write_report
from crl_bench.probes.tasks import ProbeError, chance_levels, probe_all

__all__ = ["ProbeError", "check_input_size", "describe_data", "ensure_probe_data", "probe_row", "random_init_encoder",
           "resolve_encoder_dir", "run_probe"]


def resolve_encoder_dir(path: str | Path) -> Path:
    """The checkpoint directory of ``path`` (itself, or ``path/encoder``), or an ONNX encoder file."""
    path = Path(path)
    if path.suffix == ".onnx" and path.is_file():
        return path
    for cand in (path, path / "encoder"):
        if (cand / MANIFEST_FILE).is_file():
            return cand
    raise ProbeError(f"{path} is not an encoder checkpoint (no {MANIFEST_FILE} in it or in {path / 'encoder'}) "
                     "nor an .onnx encoder file")


def random_init_encoder(architecture: str, input_size: int, seed: int):
    """A frozen (eval-mode) freshly initialised encoder, from ``seed`` (the global RNG is left alone)."""
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        return make_encoder(architecture, input_size).eval()


def _row_label(manifest: dict) -> str:
    """A probed encoder's row: its method, with the pretraining config's variant fields where they
    differ from the defaults (``crl [crl_reward_pairs=8]``: :func:`crl_bench.profiles.run_label`)."""
    from crl_bench.profiles import run_label

    config = manifest.get("config")
    return run_label({**config, "method": manifest["method"]}) if isinstance(config, dict) else manifest["method"]


def _load_all(encoders: list[Path], random_init_seeds: int) -> list[tuple[str, int, str, object]]:
    """(method, seed, source, encoder) of every row; random-init rows per (architecture, size)."""
    if not encoders and random_init_seeds < 1:
        raise ProbeError("nothing to probe: give --encoders DIR [DIR ...] and/or random-init seeds")
    out = []
    for p in encoders:
        d = resolve_encoder_dir(p)
        enc, manifest = load_encoder(d)
        seed = manifest.get("config", {}).get("seed", 0)
        out.append((_row_label(manifest), int(seed) if isinstance(seed, int) else 0, str(d), enc))
    kinds = sorted({(e.architecture, int(e.in_size)) for *_, e in out}) or [("small_cnn", 64)]
    for arch, size in kinds:
        name = FLOOR if len(kinds) == 1 else f"{FLOOR} ({arch}, {size} px)"
        out += [(name, s, f"{arch} random init, seed {s}", random_init_encoder(arch, size, s))
                for s in range(random_init_seeds)]
    if len(kinds) > 1:  # tell methods of different architectures apart too
        out = [(m if m.startswith(FLOOR) else f"{m} ({e.architecture}, {e.in_size} px)", s, src, e)
               for m, s, src, e in out]
    return out


def run_probe(encoders: list[str | Path], out: str | Path, data_dir: str | Path, image_folder: str | Path | None = None,
              random_init_seeds: int = 3, seed: int = 0, n_boot: int = 1000, grids: bool = True,
              data_config: ProbeDataConfig | None = None) -> dict:
    """Probe every encoder (plus the random-init floor) on every task; write tables and grids.

    Args:
        encoders: checkpoint directories (or run directories with ``encoder/``).
        out: output directory: ``probe_results.{md,csv,json}``, ``nn_grids/*.png``.
        data_dir: probe data directory; built here (with ``data_config`` or the defaults at the
            encoders' input size) when it holds none.
        image_folder: optional folder of class subfolders of photos (an extra ``images`` task).
        random_init_seeds: random-init encoders per architecture (0: no floor).
        seed: seed of the linear probes, the image-folder split, the grids' queries and the bootstrap.
        n_boot: bootstrap replicates of the gap intervals.
        grids: write nearest-neighbour grids.
        data_config: settings for building missing data.

    Returns:
        ``{"markdown", "paths", "rows"}``.

    Raises:
        ProbeError: nothing to probe, or an encoder whose input size differs from the data's frames.
        ProbeDataError, ImageFolderError, CheckpointError: bad data, folder or checkpoint.
    """
    t0 = time.perf_counter()
    out, data_dir = Path(out), Path(data_dir)
    rows_in = _load_all([Path(p) for p in encoders], random_init_seeds)
    folder = load_image_folder(image_folder, seed) if image_folder is not None else None
    manifest, sets = ensure_probe_data(data_dir, int(rows_in[0][3].in_size), data_config)
    for method, _, src, enc in rows_in:
        check_input_size(enc, f"{src} ({method})", manifest, data_dir)
    folder_frames = {}
    cfg = LinearProbeConfig(seed=seed)
    rows = []
    for method, s, src, enc in rows_in:
        fr = None
        if folder is not None:
            folder_frames.setdefault(enc.in_size, folder.frames(int(enc.in_size)))
            fr = (folder, folder_frames[enc.in_size])
        tag = "".join(c if c.isalnum() or c in "-_" else "_" for c in f"{method}-s{s}")
        rows.append(probe_row(method, s, src, enc, sets, cfg, fr, out / "nn_grids" / f"{tag}.png" if grids else None,
                              seed))
    gaps = bootstrap_gaps(rows, n_boot=n_boot, seed=seed)
    chance = chance_levels(sets)
    extra = {"data": data_summary(data_dir, manifest),
             "image_folder": None if folder is None else {"root": str(folder.root), "classes": folder.classes,
                                                          "images": len(folder.paths),
                                                          "test_images": int((folder.part == 2).sum())},
             "probe": probe_settings(cfg, n_boot),
             "seconds": round(time.perf_counter() - t0, 1)}
    paths = write_report(out, rows, gaps, chance, extra)
    return {"markdown": markdown_table(rows, gaps, chance), "paths": paths, "rows": rows}


def ensure_probe_data(data_dir: str | Path, image_size: int, data_config: ProbeDataConfig | None = None):
    """``(manifest, sets)`` of ``data_dir``, built first (``data_config`` or the defaults at
    ``image_size``) when it holds no probe data."""
    data_dir = Path(data_dir)
    if not (data_dir / "manifest.json").is_file():
        cfg = data_config or ProbeDataConfig(image_size=image_size)
        print(f"building probe data in {data_dir} ({cfg.image_size} px) ...", flush=True)
        build_probe_data(data_dir, cfg)
    return load_probe_data(data_dir)


def check_input_size(encoder, what: str, manifest: dict, data_dir: str | Path) -> None:
    """ProbeError unless the encoder takes the data's frame size."""
    size = int(manifest["settings"]["image_size"])
    if int(encoder.in_size) != size:
        raise ProbeError(f"encoder {what} takes {encoder.in_size} px input but the probe data in {data_dir} "
                         f"has {size} px frames; build matching data with "
                         f"`crl-bench probe-data --image-size {encoder.in_size} --out DIR` and pass --data-dir DIR")


def probe_row(method: str, seed: int, source: str, encoder, sets: dict, cfg: LinearProbeConfig, folder=None,
              grid: Path | None = None, grid_seed: int = 0) -> ProbeRow:
    """Every probe of one encoder as a table row (and its nearest-neighbour grid at ``grid``)."""
    results, timings, feats = probe_all(encoder, sets, folder, cfg)
    if grid is not None:
        neighbour_grid(feats["room"], sets["room"], grid, title=f"{method} seed {seed}: nearest val-house frames",
                       seed=grid_seed)
    print(f"probed {method} seed {seed} ({source}): features {timings['features']:.1f} s, "
          f"probes {timings['probes']:.1f} s", flush=True)
    return ProbeRow(method, seed, source, encoder.architecture, results, timings)


def data_summary(data_dir: str | Path, manifest: dict) -> dict:
    """What a probe report says about its data."""
    return {"dir": str(data_dir), "code_version": manifest.get("code_version"), "settings": manifest["settings"],
            "label_counts": manifest["label_counts"]}


def probe_settings(cfg: LinearProbeConfig, n_boot: int | None = None) -> dict:
    """What a probe report says about the probes (and the bootstrap, when ``n_boot`` is given)."""
    out = {"lr": cfg.lr, "batch_size": cfg.batch_size, "max_epochs": cfg.max_epochs, "patience": cfg.patience,
           "seed": cfg.seed}
    return out if n_boot is None else {**out, "n_boot": n_boot}


def describe_data(data_dir: str | Path) -> str:
    """A short summary of a probe data directory (frames and label counts per part)."""
    manifest, sets = load_probe_data(data_dir)
    lines = [f"probe data {data_dir} ({manifest['settings']['image_size']} px, code {manifest['code_version']})"]
    for name, s in sets.items():
        parts = {p: int((s["part"] == k).sum()) for k, p in enumerate(manifest["parts"])}
        lines.append(f"  {name}: {len(s['frames'])} frames " + json.dumps({k: v for k, v in parts.items() if v}))
    return "\n".join(lines)

