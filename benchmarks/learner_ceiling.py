"""The pretraining learner's ceiling: the `small` loop's frames/s with envs that cost nothing.

The real :class:`~crl_bench.rl.trainer.PPOTrainer` and method (PPO epochs, the SimCLR updates, the
CRL reward, the diagnostics: the `small` profile's settings, unchanged) run on a stand-in env
whose frames are random pixels made in the learner process (~0.1 ms a step), so the time per
update is the learner's alone. No loop with these learning settings can go faster in one process
on this machine than this ceiling, however fast its envs; the pretraining throughput target (BENCHMARKS.md) asks for
>= 2x BENCHMARKS.md section 10's 132-137 frames/s with the same learning per frame. Besides the
wall-clock frames/s, each variant reports the learner's CPU seconds per update (all its threads,
``getrusage``), which a busy machine inflates far less than wall time. Each variant runs in its own
process (torch's thread count is set once per process); the first ``--skip`` updates (start-up)
are left out.

Example::

    python benchmarks/learner_ceiling.py --updates 12 --skip 2 --json runs/bench/learner_ceiling.json
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import publish, stamp  # noqa: E402

SCRIPT = Path(__file__).resolve()
VARIANTS = {  # name: (PretrainConfig overrides, torch threads)
    "crl": ({}, 2),
    "crl_1thread": ({}, 1),
    "crl_inline": ({"overlap_representation": False}, 2),
    "crl_no_diagnostics": ({"diagnostics": False}, 2),
    "random": ({"method": "random"}, 2),
}


class FreeExploreEnv:
    """The trainer's batched-env interface with no simulation: random 64 px frames, 250-step episodes."""

    task = "explore"

    def __init__(self, num_envs: int, size: int, horizon: int = 250):
        import gymnasium as gym
        import torch

        self.num_envs, self.size, self.horizon = num_envs, size, horizon
        self.single_action_space = gym.spaces.Discrete(6)
        self.t = torch.zeros(num_envs, dtype=torch.long)
        self.gen = torch.Generator().manual_seed(0)

    def _obs(self) -> dict:
        import torch

        return {"rgb": torch.randint(0, 256, (self.num_envs, self.size, self.size, 3), dtype=torch.uint8,
                                     generator=self.gen)}

    def reset(self, *, seed=None, options=None):
        self.t.zero_()
        return self._obs(), {}

    def step(self, actions):
        import torch

        self.t += 1
        done = self.t >= self.horizon
        self.t[done] = 0
        obs = self._obs()
        info = {"done_mask": done.clone(), "final_obs": obs,
                "episode": {"episode_len": torch.full((self.num_envs,), self.horizon)}}
        return obs, torch.zeros(self.num_envs), torch.zeros_like(done), done, info

    def close(self) -> None:
        pass


def child(variant: str, updates: int, out: Path) -> None:
    """Run one variant in this process; write its per-update wall and CPU times to ``out``."""
    import numpy as np
    import torch

    from crl_bench.diagnostics import HELDOUT_FILE
    from crl_bench.methods import method_class
    from crl_bench.models.encoders import make_encoder
    from crl_bench.models.policy import ActorCritic
    from crl_bench.profiles import get_profile
    from crl_bench.rl.pretraining import pretraining_trainer

    overrides, threads = VARIANTS[variant]
    torch.set_num_threads(threads)
    torch.manual_seed(0)
    cfg = get_profile("small", **{"method": "crl", **overrides})
    cfg = cfg.replace(total_frames=updates * cfg.num_envs * cfg.rollout_steps, checkpoint_every=10 ** 6)
    run_dir = out.parent / f"run-{variant}"
    held = run_dir / HELDOUT_FILE  # the diagnostics' held-out frames, as random pixels (not rendered)
    held.parent.mkdir(parents=True, exist_ok=True)
    np.savez(held, frames=np.random.default_rng(0).integers(0, 256, (64, cfg.image_size, cfg.image_size, 3),
                                                              dtype=np.uint8))
    method = method_class(cfg.method)(cfg, torch.device("cpu"))
    policy = (ActorCritic(make_encoder(cfg.policy_encoder, cfg.image_size), None, hidden_size=cfg.hidden_size)
              if method.uses_policy else None)
    trainer = pretraining_trainer(cfg, FreeExploreEnv(cfg.num_envs, cfg.image_size), policy, method, run_dir,
                                  device=torch.device("cpu"))
    marks = []
    log = trainer._log

    def timed_log(row):  # one mark per update: wall clock and the process's CPU time
        ru = resource.getrusage(resource.RUSAGE_SELF)
        marks.append((time.perf_counter(), ru.ru_utime + ru.ru_stime))
        log(row)

    trainer._log = timed_log
    trainer.train(progress=False)
    out.write_text(json.dumps({"marks": marks, "frames_per_update": cfg.num_envs * cfg.rollout_steps}))


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--updates", type=int, default=12)
    p.add_argument("--skip", type=int, default=2)
    p.add_argument("--variants", nargs="+", default=list(VARIANTS), choices=list(VARIANTS))
    p.add_argument("--json", type=Path, default=None)
    p.add_argument("--child", nargs=2, metavar=("VARIANT", "OUT"), help=argparse.SUPPRESS)
    args = p.parse_args()
    if args.child:
        return child(args.child[0], args.updates, Path(args.child[1]))
    results = []
    with tempfile.TemporaryDirectory() as tmp:
        for v in args.variants:
            out = Path(tmp) / f"{v}.json"
            env = {k: val for k, val in os.environ.items() if k != "OMP_NUM_THREADS"}
            subprocess.run([sys.executable, str(SCRIPT), "--updates", str(args.updates), "--child", v, str(out)],
                           check=True, env=env)
            d = json.loads(out.read_text())
            marks = d["marks"][args.skip - 1:] if args.skip > 0 else d["marks"]
            n = len(marks) - 1
            wall, cpu = marks[-1][0] - marks[0][0], marks[-1][1] - marks[0][1]
            results.append({"variant": v, "threads": VARIANTS[v][1], "overrides": VARIANTS[v][0], "updates": n,
                            "frames_per_s": round(n * d["frames_per_update"] / wall, 1),
                            "wall_s_per_update": round(wall / n, 3), "cpu_s_per_update": round(cpu / n, 3),
                            "cpu_frames_per_s_on_2_cores": round(2 * d["frames_per_update"] / (cpu / n), 1)})
    lines = ["| variant | torch threads | updates | frames/s | wall s per update | CPU s per update | "
             "frames/s if its CPU time filled 2 cores |", "|---|---:|---:|---:|---:|---:|---:|"]
    lines += [f"| {r['variant']} | {r['threads']} | {r['updates']} | {r['frames_per_s']} | {r['wall_s_per_update']} | "
              f"{r['cpu_s_per_update']} | {r['cpu_frames_per_s_on_2_cores']} |" for r in results]
    publish({"results": results, **stamp()}, "\n".join(lines), args.json)


if __name__ == "__main__":
    main()
