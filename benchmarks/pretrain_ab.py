"""The whole pretraining loop of two or more code versions (or settings) side by side.

Each variant is a ``crl-bench pretrain`` run (the user's command) in a fresh process, with the
variant's code first on ``PYTHONPATH``, its environment variables and its ``--set`` overrides;
variants alternate within each round, so the machine's drift hits them alike (rates on the 2-core
CPU move by up to 2x between runs). Per run: the median frames/s over the updates after the
first ``--skip`` (start-up, the held-out frames' first render), the median time split of an update
(``metrics.csv``: envs, CRL reward, policy update, representation step and how long the loop
waited for it), and the run's wall time. A variant is ``NAME=DIR`` followed by ``KEY=VALUE``
items: upper-case keys are environment variables, lower-case ones config fields.

Example (today's code in /tmp/old, this checkout, in sequence and with the overlap)::

    python benchmarks/pretrain_ab.py --method crl --updates 24 --rounds 2 \\
        --variant old=/tmp/old --variant new=. --variant new_seq=. overlap_representation=false \\
        --json runs/bench/pretrain_ab.json
"""

from __future__ import annotations

import argparse
import ast
import csv
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import publish, stamp  # noqa: E402

COLUMNS = ("env_s", "reward_s", "learn_s", "rep_s", "rep_wait_s")


def parse_variant(items: list[str]) -> dict:
    """``["name=dir", "KEY=v", "field=v", ...]`` -> {name, dir, env, overrides}."""
    name, _, code = items[0].partition("=")
    if not name or not code:
        raise ValueError(f"a variant starts with NAME=DIR, got {items[0]!r}")
    env, overrides = {}, {}
    for item in items[1:]:
        k, sep, v = item.partition("=")
        if not sep:
            raise ValueError(f"variant {name}: expected KEY=VALUE, got {item!r}")
        (env if k.isupper() else overrides)[k] = v
    return {"name": name, "dir": str(Path(code).resolve()), "env": env, "overrides": overrides}


def has_set_flag(code: str) -> bool:
    """Whether the ``crl-bench pretrain`` of the code in ``code`` takes ``--set KEY=VALUE`` overrides:
    its ``pretrain`` function in ``crl_bench/cli.py`` has a ``set`` parameter (tyro makes it the flag)."""
    tree = ast.parse((Path(code) / "crl_bench" / "cli.py").read_text())
    return any(isinstance(node, ast.FunctionDef) and node.name == "pretrain"
               and any(a.arg == "set" for a in node.args.args + node.args.kwonlyargs) for node in ast.walk(tree))


def pretrain_command(code: str, method: str, profile: str, seed: int, out: Path, frames: int,
                     overrides: dict | None = None) -> list[str]:
    """The ``crl-bench pretrain`` command of a ``frames``-frame run of the code in ``code`` (without
    checkpoints); ``overrides`` are ``--set`` config fields, which code from before ``--set`` refuses."""
    overrides = overrides or {}
    cmd = ["crl-bench", "pretrain", "--method", method, "--profile", profile, "--seed", str(seed), "--out", str(out)]
    if has_set_flag(code):
        sets = {"total_frames": str(frames), "checkpoint_every": "1000000", **overrides}
        return cmd + ["--set", *[f"{k}={x}" for k, x in sets.items()]]
    if overrides:
        raise ValueError(f"the code in {code} has no --set flag, so no config fields can be set")
    return cmd + ["--total-frames", str(frames)]  # code from before `--set` (e.g. section 10's 725822a)


def run_variant(v: dict, method: str, profile: str, updates: int, skip: int, seed: int) -> dict:
    """One run of variant ``v``; its medians, wall time and the code it imported."""
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "run"
        from crl_bench.profiles import get_profile

        base = get_profile(profile)
        cmd = pretrain_command(v["dir"], method, profile, seed, out, updates * base.num_envs * base.rollout_steps,
                               v["overrides"])
        env = {**os.environ, "PYTHONPATH": v["dir"], "OMP_NUM_THREADS": os.environ.get("OMP_NUM_THREADS", ""),
               **v["env"]}
        if not env["OMP_NUM_THREADS"]:
            env.pop("OMP_NUM_THREADS")
        t0 = time.perf_counter()
        proc = subprocess.run(cmd, capture_output=True, text=True, env=env)
        wall = time.perf_counter() - t0
        if proc.returncode != 0:
            raise RuntimeError(f"variant {v['name']}: {' '.join(cmd)} failed:\n{proc.stderr[-3000:]}")
        rows = list(csv.DictReader(open(out / "metrics.csv")))
    timed = rows[skip:] or rows
    med = {k: statistics.median(float(r[k]) for r in timed) if k in timed[0] and timed[0][k] != "" else 0.0
           for k in ("fps", *COLUMNS)}
    return {"variant": v["name"], "updates": len(rows), "wall_s": wall, **{f"median_{k}": x for k, x in med.items()}}


def format_report(data: dict) -> str:
    """Markdown: one row per run, then each variant's mean frames/s and its ratio to the first's."""
    lines = [f"`{data['profile']}` pretraining loop, method {data['method']}, {data['updates']} updates per run "
             f"(medians over updates {data['skip'] + 1}-{data['updates']}); {data['date']}, loadavg {data['loadavg']}",
             "", "| round | variant | frames/s | envs s | CRL reward s | policy update s | representation s | "
             "waited for it s | wall s |", "|---:|---|---:|---:|---:|---:|---:|---:|---:|"]
    for r in data["results"]:
        lines.append(f"| {r['round']} | {r['variant']} | {r['median_fps']:.1f} | {r['median_env_s']:.2f} | "
                     f"{r['median_reward_s']:.2f} | {r['median_learn_s']:.2f} | {r['median_rep_s']:.2f} | "
                     f"{r['median_rep_wait_s']:.2f} | {r['wall_s']:.0f} |")
    names = list(dict.fromkeys(r["variant"] for r in data["results"]))
    mean = {n: statistics.mean(r["median_fps"] for r in data["results"] if r["variant"] == n) for n in names}
    lines += ["", "| variant | code | settings | mean frames/s | vs " + names[0] + " |", "|---|---|---|---:|---:|"]
    for v in data["variants"]:
        settings = " ".join(f"{k}={x}" for k, x in {**v["env"], **v["overrides"]}.items()) or "-"
        lines.append(f"| {v['name']} | `{v['dir']}` | {settings} | {mean[v['name']]:.1f} | "
                     f"{mean[v['name']] / mean[names[0]]:.2f}x |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--variant", nargs="+", action="append", required=True, metavar="ITEM",
                   help="NAME=DIR [KEY=VALUE ...] (upper-case keys: environment; lower-case: config fields)")
    p.add_argument("--method", default="crl")
    p.add_argument("--profile", default="small")
    p.add_argument("--updates", type=int, default=24, help="PPO updates per run")
    p.add_argument("--skip", type=int, default=2, help="first updates left out of the medians")
    p.add_argument("--rounds", type=int, default=2, help="runs per variant, alternating")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--json", type=Path, default=None)
    args = p.parse_args(argv)
    variants = [parse_variant(items) for items in args.variant]
    results = []
    for rnd in range(1, args.rounds + 1):
        for v in variants:
            res = run_variant(v, args.method, args.profile, args.updates, args.skip, args.seed)
            results.append({"round": rnd, **res})
            print(json.dumps(results[-1]), file=sys.stderr, flush=True)
    data = {**stamp(), "method": args.method, "profile": args.profile, "updates": args.updates, "skip": args.skip,
            "variants": variants, "results": results}
    return publish(data, format_report(data), args.json)


if __name__ == "__main__":
    main()
