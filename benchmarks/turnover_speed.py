"""Episode turnover: what a policy that ends its episodes at once costs (env resets, LSTM updates).

A downstream agent whose policy calls STOP at the first step starts an episode every step. Two
costs then dominate a training cell, and this script measures each side by side in one run:

1. **env**: per task, ``env.step(STOP)`` + ``env.reset()`` in ``episodes="random"`` mode (the
   downstream training setting: the ``small`` profile's start distances, 64 px, one env) against
   ``env.step`` with random moves in the same env, in ms. Split: the renders per reset (ImageNav
   renders its goal image too) and the geodesic field of each new goal, timed here both ways on
   the same goals: the full Dijkstra and the one stopped at the start-distance range's end
   (what ``NavEnv`` runs for random starts).
2. **lstm**: ``ActorCritic``'s LSTM over a (T, B) rollout minibatch, forward + backward, with
   episode starts at every step, at 3 steps, or none: the packed call the trainer uses
   (:func:`crl_bench.models.policy.run_rnn_over_episodes`) against one call per stretch between
   starts (the previous implementation, kept here as the reference).

Example (the figures in ``BENCHMARKS.md``)::

    python benchmarks/turnover_speed.py --json runs/bench/turnover.json
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import publish, stamp  # noqa: E402

import crl_bench.tasks  # noqa: E402,F401  (registers the tasks)
from crl_bench.embodiment import MOVE_FORWARD, STOP, TURN_LEFT, TURN_RIGHT  # noqa: E402
from crl_bench.models.policy import run_rnn_over_episodes  # noqa: E402
from crl_bench.profiles import DOWNSTREAM_PROFILES  # noqa: E402
from crl_bench.registry import task_id, task_names  # noqa: E402
from crl_bench.scenes.goal_fields import candidate_limit  # noqa: E402


def _stretch_loop(rnn, x, state0, starts):
    """The previous ``evaluate_actions`` LSTM: one call per stretch between steps where some env starts."""
    inner = (starts[1:].any(dim=1).nonzero().flatten() + 1).tolist()
    cuts = [0, *inner, starts.shape[0]]
    h, c = state0
    outs = []
    for a, b in zip(cuts[:-1], cuts[1:]):
        keep = (~starts[a]).float().view(1, -1, 1)
        out, (h, c) = rnn(x[a:b], (h * keep, c * keep))
        outs.append(out)
    return torch.cat(outs)


def bench_env(task: str, steps: int) -> dict:
    prof = DOWNSTREAM_PROFILES["small"]
    env = gym.make(task_id(task), split="train", episodes="random", image_size=prof.image_size,
                   max_episode_steps=prof.max_episode_steps, min_steps_per_house=prof.min_steps_per_house,
                   distance_range=prof.train_distance)
    base = env.unwrapped
    rng = np.random.default_rng(0)
    try:
        env.reset(seed=0)
        for _ in range(20):  # warm-up
            env.step(STOP)
            env.reset()
        renders, t = base.render_count, time.perf_counter()
        for _ in range(steps):
            env.step(STOP)
            env.reset()
        stop_ms = (time.perf_counter() - t) / steps * 1e3
        renders_per_reset = (base.render_count - renders) / steps
        env.reset()
        t = time.perf_counter()
        for _ in range(steps):
            _, _, term, trunc, _ = env.step(int(rng.choice([MOVE_FORWARD, TURN_LEFT, TURN_RIGHT])))
            if bool(term.any() or trunc.any()):
                env.reset()
        move_ms = (time.perf_counter() - t) / steps * 1e3
        # Geodesic fields of random goals in the loaded house: full vs stopped at the range's end.
        house, grid = base.houses[0], base.grids[0]
        goals = [base.sample_goal(house, grid, rng) for _ in range(50)]
        cells = [base.goal_cells(house, grid, g) for g in goals if g is not None]
        times = {}
        for name, limit in (("full", None), ("limited", candidate_limit(base.schedule.distance_range))):
            t = time.perf_counter()
            for c in cells:
                grid.distance_field(c, limit=limit)
            times[name] = (time.perf_counter() - t) / len(cells) * 1e3
    finally:
        env.close()
    return {"task": task, "stop_reset_ms": stop_ms, "move_step_ms": move_ms, "renders_per_reset": renders_per_reset,
            "field_full_ms": times["full"], "field_limited_ms": times["limited"], "steps": steps}


def bench_lstm(hidden: int, num_steps: int, batch: int, repeats: int) -> list[dict]:
    torch.manual_seed(0)
    in_dim = 2 * 512 + 32 + 32  # visual fc (rgb + goal image) + goal + previous-action embeddings
    rnn = torch.nn.LSTM(in_dim, hidden)
    x = torch.randn(num_steps, batch, in_dim, requires_grad=True)
    state0 = (torch.zeros(1, batch, hidden), torch.zeros(1, batch, hidden))
    patterns = {"every step": torch.ones(num_steps, batch, dtype=torch.bool),
                "3 episodes": torch.zeros(num_steps, batch, dtype=torch.bool),
                "none": torch.zeros(num_steps, batch, dtype=torch.bool)}
    patterns["3 episodes"][[0, num_steps // 3, 2 * num_steps // 3]] = True
    rows = []
    for name, starts in patterns.items():
        row = {"hidden": hidden, "T": num_steps, "B": batch, "starts": name}
        for impl, fn in (("stretch loop", _stretch_loop), ("packed", run_rnn_over_episodes)):
            fn(rnn, x, state0, starts).sum().backward()  # warm-up
            runs = []
            for _ in range(repeats):
                t = time.perf_counter()
                fn(rnn, x, state0, starts).sum().backward()
                runs.append((time.perf_counter() - t) * 1e3)
            row[impl] = statistics.median(runs)
        rows.append(row)
    return rows


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--tasks", nargs="+", default=list(task_names(goal=True)), help="goal tasks to time resets of")
    ap.add_argument("--steps", type=int, default=300, help="timed STOP+reset pairs (and moves) per task")
    ap.add_argument("--hidden", type=int, nargs="+", default=[256, 512], help="LSTM hidden sizes")
    ap.add_argument("--rollout", type=int, nargs=2, default=[64, 1], metavar=("T", "B"),
                    help="minibatch shape (the small profile: 64 steps x 1 env per minibatch)")
    ap.add_argument("--repeats", type=int, default=10, help="timed LSTM fwd+bwd per cell (median shown)")
    ap.add_argument("--json", type=Path, default=None, help="also write the results here")
    args = ap.parse_args(argv)
    torch.set_num_threads(1)  # as a downstream learner next to its env workers on 2 cores

    envs = [bench_env(t, args.steps) for t in args.tasks]
    lstm = [r for h in args.hidden for r in bench_lstm(h, *args.rollout, args.repeats)]
    lines = ["| task | STOP + reset ms | move step ms | renders per reset | goal field full ms | limited ms |",
             "|---|---:|---:|---:|---:|---:|"]
    lines += [f"| {r['task']} | {r['stop_reset_ms']:.2f} | {r['move_step_ms']:.2f} | {r['renders_per_reset']:.2f} "
              f"| {r['field_full_ms']:.2f} | {r['field_limited_ms']:.2f} |" for r in envs]
    lines += ["", "| LSTM hidden | T x B | episode starts | stretch loop ms | packed ms | speed-up |",
              "|---:|---|---|---:|---:|---:|"]
    lines += [f"| {r['hidden']} | {r['T']} x {r['B']} | {r['starts']} | {r['stretch loop']:.1f} | {r['packed']:.1f} "
              f"| {r['stretch loop'] / r['packed']:.1f}x |" for r in lstm]
    data = {"env": envs, "lstm": lstm, **stamp(), "torch_threads": 1}
    return publish(data, "\n".join(lines), args.json)


if __name__ == "__main__":
    main()
