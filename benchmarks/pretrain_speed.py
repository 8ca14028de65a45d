"""Pretraining throughput per representation encoder, split into simulate / render / learn time,
and the peak memory of the run.

Each encoder runs a short CRL pretraining (the ``small`` profile: 2 env processes at 64 px,
small-CNN policy) in a fresh process with only the representation encoder changed, for
``--updates`` PPO updates. Per update the trainer logs (``metrics.csv``): ``env_s`` (stepping the
envs, wall time), of which ``render_s`` (the workers' rendering, averaged over workers, since they
render in parallel) and ``simulate_s`` (the rest: actions, collision, metrics, inter-process
transfer), ``reward_s`` (the CRL reward: the representation on the new frames), ``learn_s`` (PPO
epochs + SimCLR updates). The first update (start-up) is left out of the medians. Peak memory:
the learner process's max RSS and the largest env worker's (``getrusage``).

Example::

    python benchmarks/pretrain_speed.py --encoders small_cnn resnet18_gn resnet50_gn --updates 4 \\
        --json runs/bench/pretrain_speed.json
    python benchmarks/pretrain_speed.py --profile paper --encoders resnet50_gn --backend gpu --num-envs 256 \\
        --updates 4     # paper-scale CRL on a GPU (frames/s -> hours for 10M frames)
"""

from __future__ import annotations

import argparse
import csv
import json
import resource
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import publish, stamp  # noqa: E402

SCRIPT = Path(__file__).resolve()
TIMES = ("env_s", "render_s", "simulate_s", "reward_s", "learn_s")


def run_one(encoder: str, updates: int, profile: str, out: Path, overrides: dict | None = None) -> dict:
    """One short pretraining run in this process; the per-update medians and peak memory."""
    from crl_bench.pretrain import run_pretraining
    from crl_bench.profiles import get_profile

    base = get_profile(profile, method="crl", **(overrides or {}))
    cfg = base.replace(encoder=encoder, total_frames=updates * base.num_envs * base.rollout_steps,
                       checkpoint_every=10**6)
    run_pretraining(cfg, out, progress=False)
    rows = list(csv.DictReader(open(out / "metrics.csv")))
    timed = rows[1:] or rows
    med = {k: statistics.median(float(r[k]) for r in timed) for k in ("fps", "collect_s", *TIMES)}
    self_kb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    child_kb = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    return {"encoder": encoder, "updates": len(rows), "frames_per_update": cfg.num_envs * cfg.rollout_steps,
            "image_size": cfg.image_size, "num_envs": cfg.num_envs, **{f"median_{k}": v for k, v in med.items()},
            "peak_rss_learner_mib": self_kb / 1024, "peak_rss_env_worker_mib": child_kb / 1024}


def format_report(data: dict) -> str:
    """Markdown table of the results."""
    lines = [f"Pretraining throughput ({data['profile']} profile, CRL, {data['results'][0]['num_envs']} env "
             f"processes at {data['results'][0]['image_size']} px; {data['date']}, loadavg {data['loadavg']}):", "",
             "| encoder | frames/s | per update s | env s (render + simulate) | reward s | learn s | "
             "peak RSS learner MiB | peak RSS env worker MiB |",
             "|---|---:|---:|---:|---:|---:|---:|---:|"]
    for r in data["results"]:
        total = r["frames_per_update"] / r["median_fps"]
        lines.append(f"| {r['encoder']} | {r['median_fps']:.1f} | {total:.2f} | {r['median_env_s']:.2f} "
                     f"({r['median_render_s']:.2f} + {r['median_simulate_s']:.2f}) | {r['median_reward_s']:.2f} | "
                     f"{r['median_learn_s']:.2f} | {r['peak_rss_learner_mib']:.0f} | "
                     f"{r['peak_rss_env_worker_mib']:.0f} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--encoders", nargs="+", default=["small_cnn", "resnet18_gn", "resnet50_gn"])
    p.add_argument("--updates", type=int, default=4, help="PPO updates per encoder (the first is not timed)")
    p.add_argument("--profile", default="small", help="pretraining profile the runs start from")
    p.add_argument("--backend", default=None, help="override the profile's env backend (cpu, gpu)")
    p.add_argument("--num-envs", type=int, default=None, help="override the profile's number of envs")
    p.add_argument("--device", default=None, help="override the learner's device (cpu, cuda)")
    p.add_argument("--json", type=Path, default=None)
    p.add_argument("--one", default=None, help=argparse.SUPPRESS)  # internal: run one encoder here
    p.add_argument("--out", type=Path, default=None, help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    overrides = {k: v for k, v in (("backend", args.backend), ("num_envs", args.num_envs), ("device", args.device))
                 if v is not None}
    if args.one:
        res = run_one(args.one, args.updates, args.profile, args.out, overrides)
        print("RESULT " + json.dumps(res))
        return res
    results = []
    for enc in args.encoders:  # a fresh process per encoder: its own peak memory
        with tempfile.TemporaryDirectory() as tmp:
            cmd = [sys.executable, str(SCRIPT), "--one", enc, "--updates", str(args.updates), "--profile",
                   args.profile, "--out", str(Path(tmp) / "run")]
            for k, v in overrides.items():
                cmd += [f"--{k.replace('_', '-')}", str(v)]
            proc = subprocess.run(cmd, capture_output=True, text=True)
            lines = [ln for ln in proc.stdout.splitlines() if ln.startswith("RESULT ")]
            if proc.returncode != 0 or not lines:
                raise RuntimeError(f"{' '.join(cmd)} failed:\n{proc.stderr[-3000:]}")
            results.append(json.loads(lines[-1][len("RESULT "):]))
    data = {**stamp(), "profile": args.profile, "overrides": overrides, "results": results}
    return publish(data, format_report(data), args.json)


if __name__ == "__main__":
    main()
