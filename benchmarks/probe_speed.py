"""How long the probes take: rendering the probe data sets once, and probing one encoder on every task.

    python benchmarks/probe_speed.py                                   # the benchmark's data sets, 64 px
    python benchmarks/probe_speed.py --encoder baselines/pretrain_small/crl/encoder --json runs/bench/probe_speed.json
    python benchmarks/probe_speed.py --val-houses 3 --test-houses 2 --room-per-class 10 --free-per-bin 6  # a quick look

Times, in one process: ``build`` (pose sampling, labels, rendering with the real env, writing the
npz files), ``load`` (reading them back), then for the encoder: ``features`` (every frame through
the frozen encoder) and ``probes`` (linear probes, k-NN, retrieval), and the nearest-neighbour grid.
Targets: build <= 5 min, one small-CNN encoder on all tasks <= 2 min on a 2-core CPU.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from common import publish, stamp  # noqa: E402

DEFAULT_ENCODER = Path(__file__).resolve().parent.parent / "baselines" / "pretrain_small" / "crl" / "encoder"


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--encoder", type=Path, default=DEFAULT_ENCODER, help="encoder checkpoint directory")
    p.add_argument("--data-dir", type=Path, default=None, help="where to build the data (default: a temp dir)")
    p.add_argument("--image-size", type=int, default=64)
    p.add_argument("--val-houses", type=int, default=25)
    p.add_argument("--test-houses", type=int, default=50)
    p.add_argument("--room-per-class", type=int, default=500)
    p.add_argument("--free-per-bin", type=int, default=400)
    p.add_argument("--anchors", type=int, default=12)
    p.add_argument("--json", type=Path, default=None, help="also write the results here")
    return p


def measure(args: argparse.Namespace) -> dict:
    """Build the data, then probe the encoder; returns settings, counts and seconds."""
    from crl_bench.checkpoint import load_encoder
    from crl_bench.probes.data import ProbeDataConfig, build_probe_data, load_probe_data
    from crl_bench.probes.grids import neighbour_grid
    from crl_bench.probes.tasks import probe_all

    cfg = ProbeDataConfig(image_size=args.image_size, val_houses=tuple(range(args.val_houses)),
                          test_houses=tuple(range(args.test_houses)), room_per_class=args.room_per_class,
                          free_per_bin=args.free_per_bin, anchors=args.anchors, distractors=args.anchors)
    with tempfile.TemporaryDirectory() as tmp:
        data_dir = args.data_dir or Path(tmp) / "probe_data"
        start = stamp()
        t0 = time.perf_counter()
        manifest = build_probe_data(data_dir, cfg)
        t1 = time.perf_counter()
        _, sets = load_probe_data(data_dir)
        t2 = time.perf_counter()
        encoder, enc_manifest = load_encoder(args.encoder)
        results, timings, feats = probe_all(encoder, sets)
        t3 = time.perf_counter()
        neighbour_grid(feats["room"], sets["room"], Path(tmp) / "grid.png")
        t4 = time.perf_counter()
    frames = {name: int(len(s["frames"])) for name, s in sets.items()}
    return {"start": start, "end": stamp(), "settings": manifest["settings"], "frames": frames,
            "encoder": {"path": str(args.encoder), "method": enc_manifest["method"],
                        "architecture": enc_manifest["architecture"]},
            "seconds": {"build": round(t1 - t0, 1), "load": round(t2 - t1, 1), "features": timings["features"],
                        "probes": timings["probes"], "probe_encoder_total": round(t3 - t2, 1),
                        "grid": round(t4 - t3, 1)},
            "metrics": {t: r.metrics for t, r in results.items()}}


def format_report(d: dict) -> str:
    """The Markdown lines of a measurement."""
    s, f = d["seconds"], d["frames"]
    return "\n".join([
        f"probe data: {f['room']} room + {f['free']} free-space + {f['place']} same-place frames "
        f"({d['settings']['image_size']} px, {len(d['settings']['val_houses'])} val + "
        f"{len(d['settings']['test_houses'])} test houses)",
        "",
        "| step | seconds |",
        "|---|---|",
        f"| render the probe data sets (sample, label, render, write) | {s['build']} |",
        f"| load them | {s['load']} |",
        f"| probe one encoder ({d['encoder']['architecture']}, {d['encoder']['method']}): features | {s['features']} |",
        f"| probe one encoder: linear probes, k-NN, retrieval | {s['probes']} |",
        f"| probe one encoder: total | {s['probe_encoder_total']} |",
        f"| nearest-neighbour grid | {s['grid']} |",
        "",
        f"load average at start {d['start']['loadavg']}, at end {d['end']['loadavg']} ({d['end']['date']})",
    ])


def main(argv: list[str] | None = None) -> dict:
    """Run the benchmark, print the report, write the JSON when asked."""
    args = build_parser().parse_args(argv)
    data = measure(args)
    return publish(data, format_report(data), args.json)


if __name__ == "__main__":
    main()
