"""Where a crl-bench env step's time goes on the CPU: timers, per-thread CPU, and (under py-spy) a
sampling profile of the stepping thread grouped into the step's parts.

One process, ``CRL-Explore-v0`` on one house (``val`` 3 by default, as ``env_speed.py``), random
MOVE_FORWARD / TURN_LEFT / TURN_RIGHT steps, the RGB observation converted to numpy each step (as
``env_speed.py``'s env loop). Reports:

- steps/s and the mean step time; of it, the env's render time (``render_seconds``: SAPIEN's
  ``update_render`` + ``take_picture`` when the camera moves, then ``get_picture``'s wait and
  readback and the conversion to a torch tensor in the observation; the rasterising between them
  runs in lavapipe's threads, beside the rest of the step), the coverage metrics'
  (``Coverage.update`` + ``metrics``, timed by a wrapper) and the rest (embodiment, other metrics,
  ManiSkill's and Gymnasium's wrappers, our Python);
- CPU seconds per thread name over the timed steps (``/proc/self/task/*/stat``): the Python thread
  and lavapipe's rasteriser threads (``llvmpipe-N``), so what lavapipe's own threads do is seen.

With ``--profile OUT.txt`` the script runs itself under ``py-spy record --format raw`` and
groups the samples of the stepping thread by the innermost part of the step each falls in
(:func:`parts`, first match from the innermost frame outwards; a native call's time, SAPIEN's
waits for lavapipe included, is the Python line that made it).

Usage::

    python benchmarks/step_breakdown.py --size 64 128 --steps 600 [--profile runs/bench/profile]
"""

from __future__ import annotations

import argparse
import collections
import json
import os
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from loop_cpu import thread_cpu  # noqa: E402


def _sapien_call_sites() -> dict[str, str]:
    """``file:line)`` of ManiSkill's calls into SAPIEN's camera (py-spy names the calling Python
    line; the native call itself, and its wait for lavapipe, is spent there)."""
    import importlib.util

    root = Path(importlib.util.find_spec("mani_skill").origin).parent  # read, not imported
    lines = (root / "utils" / "structs" / "render_camera.py").read_text().splitlines()
    site = {}
    for call in (".take_picture(", ".get_picture("):
        ks = [i for i, line in enumerate(lines, 1) if call in line and "def " not in line]
        site[call] = tuple(f"render_camera.py:{k})" for k in ks)
    return site


def parts() -> tuple[tuple[str, tuple[str, ...]], ...]:
    """(part, substrings of a frame, any of which puts the sample in the part), innermost first."""
    site = _sapien_call_sites()
    return (
        ("SAPIEN take_picture (wait for the previous frame, submit)", site[".take_picture("]),
        ("SAPIEN get_picture (wait for this frame, readback to host)", site[".get_picture("]),
        ("SAPIEN update_render (scene update)", ("update_render (",)),
        ("ManiSkill sensor obs (to torch)", ("mani_skill/sensors", "render_camera.py", "_get_obs_sensor_data (")),
        ("crl-bench render cache / camera pose", ("crl_bench/envs/camera.py",)),
        ("crl-bench coverage metrics (tiles, swept cells, seen floor)", ("crl_bench/envs/coverage.py",)),
        ("obs to numpy (the loop)", ("_to_numpy (",)),
        ("crl-bench env (embodiment, metrics, info)", ("crl_bench/",)),
        ("ManiSkill env / wrappers", ("mani_skill/",)),
        ("Gymnasium wrappers", ("gymnasium/",)),
        ("torch", ("torch/",)),
    )


def _thread_cpu() -> dict[str, float]:
    """CPU seconds (user + system) of this process's threads, summed by thread name."""
    out: dict[str, float] = collections.defaultdict(float)
    for (_, _, name), seconds in thread_cpu(os.getpid()).items():
        out["llvmpipe-*" if name.startswith("llvmpipe") else name] += seconds
    return dict(out)


def _to_numpy(obs):
    return obs["rgb"].cpu().numpy()


def _loop(env, actions) -> None:
    """The stepping loop (the profile keeps only the samples inside it)."""
    for a in actions:
        _to_numpy(env.step(int(a))[0])


class _Timed:
    """Wraps a method of a class with a perf_counter accumulator (seconds, calls)."""

    def __init__(self, cls, name: str):
        self.cls, self.name, self.real, self.seconds, self.calls = cls, name, getattr(cls, name), 0.0, 0
        timed = self

        def wrapper(*a, **k):
            t = time.perf_counter()
            try:
                return timed.real(*a, **k)
            finally:
                timed.seconds += time.perf_counter() - t
                timed.calls += 1

        setattr(cls, name, wrapper)

    def restore(self) -> None:
        setattr(self.cls, self.name, self.real)


def measure(size: int, steps: int, warmup: int, split: str, index: int, seed: int) -> dict:
    """Time ``steps`` random steps of the env at ``size`` px (after ``warmup``)."""
    import gymnasium as gym
    import numpy as np
    import torch

    import crl_bench.tasks  # noqa: F401  (registers the tasks)
    from crl_bench.envs.coverage import Coverage

    torch.set_num_threads(1)
    env = gym.make("CRL-Explore-v0", split=split, house_indices=[index], image_size=size)
    rng = np.random.default_rng(seed)
    try:
        env.reset(seed=seed)
        _loop(env, rng.choice((1, 2, 3), size=warmup))
        base = env.unwrapped
        timers = [_Timed(Coverage, "update"), _Timed(Coverage, "metrics")]
        r0, n0, cpu0, t0 = base.render_seconds, base.render_count, _thread_cpu(), time.perf_counter()
        _loop(env, rng.choice((1, 2, 3), size=steps))
        wall = time.perf_counter() - t0
        for t in timers:
            t.restore()
        cpu1, render_s, renders = _thread_cpu(), base.render_seconds - r0, base.render_count - n0
    finally:
        env.close()
    cpu = {k: round(cpu1.get(k, 0.0) - cpu0.get(k, 0.0), 3) for k in cpu1}
    return {"size": size, "steps": steps, "steps_per_s": steps / wall, "step_ms": 1000 * wall / steps,
            "render_ms_per_step": 1000 * render_s / steps, "renders": renders,
            "coverage_ms_per_step": 1000 * sum(t.seconds for t in timers) / steps,
            "other_ms_per_step": 1000 * (wall - render_s - sum(t.seconds for t in timers)) / steps, "wall_s": wall,
            "thread_cpu_s": {k: v for k, v in sorted(cpu.items(), key=lambda kv: -kv[1]) if v > 0}}


def group_profile(raw: Path) -> dict[str, float]:
    """Shares of the stepping thread's samples per part (py-spy ``--format raw``: one stack per
    line, frames outermost first, separated by ';', then the count)."""
    counts: dict[str, int] = collections.Counter()
    table = parts()
    for line in raw.read_text().splitlines():
        stack, _, n = line.rpartition(" ")
        if "_loop (" not in stack:
            continue  # not the stepping loop (start-up, other threads)
        frames = stack.split(";")
        part = next((p for f in reversed(frames) for p, keys in table if any(k in f for k in keys)), "other")
        counts[part] += int(n)
    total = sum(counts.values()) or 1
    return {p: round(counts[p] / total, 4) for p, _ in (*table, ("other", ()))} | {"samples": total}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--size", type=int, nargs="+", default=[64, 128])
    p.add_argument("--steps", type=int, default=600)
    p.add_argument("--warmup", type=int, default=30)
    p.add_argument("--split", default="val")
    p.add_argument("--index", type=int, default=3)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--profile", type=Path, default=None, help="also profile with py-spy; samples to OUT-<size>.txt")
    p.add_argument("--json", type=Path, default=None)
    args = p.parse_args(argv)
    results = []
    for size in args.size:
        row = measure(size, args.steps, args.warmup, args.split, args.index, args.seed)
        if args.profile is not None:
            out = args.profile.with_name(f"{args.profile.name}-{size}.txt")
            out.parent.mkdir(parents=True, exist_ok=True)
            cmd = ["py-spy", "record", "--rate", "250", "--format", "raw", "--output", str(out), "--",
                   sys.executable, __file__, "--size", str(size), "--steps", str(args.steps), "--split", args.split,
                   "--index", str(args.index), "--seed", str(args.seed), "--warmup", str(args.warmup)]
            subprocess.run(cmd, check=True, capture_output=True)
            row["profile"] = group_profile(out)
        results.append(row)
        print(json.dumps(row, indent=1), flush=True)
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(results, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
