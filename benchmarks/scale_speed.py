"""Batched env steps/s against the number of parallel envs, on either backend.

``--backend gpu``: ManiSkill's ``physx_cuda`` simulation with GPU-batched rendering, ``num_envs``
sub-scenes in one process (a different house per sub-scene). ``--backend cpu``: one env per
worker process (``crl_bench.envs.vector``), so ``num_envs`` is bounded by the cores. Each count
builds the batched env (timed: ``make_s``), resets it, takes ``--warmup`` untimed steps, then
``--steps`` timed steps with random actions from {MOVE_FORWARD, TURN_LEFT, TURN_RIGHT}
(auto-resets at episode ends included: a learner pays for them too). steps/s counts every
sub-env: ``num_envs * steps / seconds``.

Examples::

    python benchmarks/scale_speed.py --backend gpu --num-envs 1 16 64 256 1024 --size 128 --json runs/bench/gpu.json
    python benchmarks/scale_speed.py --backend cpu --num-envs 1 2 --size 128
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import publish, stamp  # noqa: E402


def device_name(backend: str) -> str:
    """The GPU's name on the gpu backend, else the CPU model."""
    import torch

    if backend == "gpu" and torch.cuda.is_available():
        return torch.cuda.get_device_name(0)
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return f"{line.split(':', 1)[1].strip()} ({os.cpu_count()} cores)"
    except OSError:
        pass
    return platform.processor() or "unknown"


def measure(task: str, backend: str, num_envs: int, size: int, steps: int, warmup: int, seed: int = 0,
            actions_kind: str = "random") -> dict:
    """Steps/s of one batched env of ``num_envs`` sub-envs (``actions_kind``: random moves, or
    ``stop``: STOP every step, i.e. an episode end and reset every step, as a collapsed policy)."""
    import torch

    from crl_bench.envs.vector import make_vector_env

    t0 = time.perf_counter()
    envs = make_vector_env(task, num_envs, seed=seed, backend=backend, image_size=size)
    try:
        obs, _ = envs.reset(seed=seed)
        make_s = time.perf_counter() - t0
        gen = torch.Generator().manual_seed(seed)

        def actions():
            if actions_kind == "stop":
                return torch.zeros(num_envs, dtype=torch.long)
            return torch.randint(1, 4, (num_envs,), generator=gen)

        for _ in range(warmup):
            obs, *_ = envs.step(actions())
        if torch.cuda.is_available():
            torch.cuda.synchronize()
        t = time.perf_counter()
        for _ in range(steps):
            obs, *_ = envs.step(actions())
        rgb = obs["rgb"]
        if rgb.is_cuda:
            torch.cuda.synchronize()
        seconds = time.perf_counter() - t
        mem = torch.cuda.max_memory_allocated() / 2**20 if torch.cuda.is_available() else None
        return {"num_envs": num_envs, "steps_per_s": num_envs * steps / seconds, "seconds": seconds,
                "make_s": make_s, "rgb_shape": list(rgb.shape), "mean_pixel": float(rgb.float().mean()),
                "distinct_first_frames": int(torch.unique(rgb.reshape(num_envs, -1).float().mean(1)).numel()),
                "cuda_max_allocated_mib": mem}
    finally:
        envs.close()


def format_report(data: dict) -> str:
    """Markdown table of the results."""
    lines = [f"Env steps/s vs num_envs: {data['task']}, {data['backend']} backend, {data['size']}x{data['size']} RGB, "
             f"{data['actions']} actions, LP_NUM_THREADS {data['LP_NUM_THREADS']}; {data['device']}; "
             f"{data['date']}", "",
             "| num_envs | steps/s | per-env steps/s | build + reset s | GPU memory MiB |",
             "|---:|---:|---:|---:|---:|"]
    for r in data["results"]:
        mem = "-" if r["cuda_max_allocated_mib"] is None else f"{r['cuda_max_allocated_mib']:.0f}"
        lines.append(f"| {r['num_envs']} | {r['steps_per_s']:.1f} | {r['steps_per_s'] / r['num_envs']:.1f} | "
                     f"{r['make_s']:.1f} | {mem} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--backend", choices=("cpu", "gpu"), default="gpu")
    p.add_argument("--num-envs", type=int, nargs="+", default=[1, 16, 64, 256, 1024])
    p.add_argument("--size", type=int, default=128)
    p.add_argument("--steps", type=int, default=200)
    p.add_argument("--warmup", type=int, default=20)
    p.add_argument("--task", default="explore")
    p.add_argument("--actions", choices=("random", "stop"), default="random",
                   help="random MOVE_FORWARD/TURN_LEFT/TURN_RIGHT, or STOP every step (a reset every step; with "
                        "the tasks' default of a new house per episode, this times house loading)")
    p.add_argument("--json", type=Path, default=None)
    args = p.parse_args(argv)
    results = []
    for n in args.num_envs:
        results.append(measure(args.task, args.backend, n, args.size, args.steps, args.warmup,
                               actions_kind=args.actions))
        print(json.dumps(results[-1]), flush=True)
    data = {**stamp(), "task": args.task, "backend": args.backend, "size": args.size, "actions": args.actions,
            "LP_NUM_THREADS": os.environ.get("LP_NUM_THREADS", "unset (workers: cores // workers)"),
            "device": device_name(args.backend), "results": results}
    return publish(data, format_report(data), args.json)


if __name__ == "__main__":
    main()
