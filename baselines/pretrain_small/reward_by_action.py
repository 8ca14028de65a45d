"""What the CRL reward pays for each action: the reward of the frame each action arrives at.

For each run directory with a checkpoint (``checkpoint/state.safetensors``; the run's final one
once it finished) of a method with a SimCLR model (crl, atc: the model whose reward PPO was paid;
random, counts: the same reward, never paid), a random walker (uniform over the five actions
other than STOP, as the random method) takes ``--steps`` steps in each of ``--houses`` houses of
``--split``. Every arrived frame gets the raw CRL reward ``1 - z1.z2`` averaged over ``--draws``
augmentation draws, and is grouped by what the step did: a forward move that moved, one that
was blocked (the frame unchanged), a turn, a look that changed the view, and a look at the pitch
limit (unchanged); and, across actions, by whether the camera's pitch is at its limit after the
step. Per house: the mean reward of each group and the differences named in the table, averaged
over the method's runs (seeds; every run scores the same walk); then the mean (standard error)
over houses, since which frames the walk meets moves these means far more than the seed does.

If the frames that forward moves reach paid less than those of the other actions, a PPO policy
on this reward would learn to move less; this measures whether they do. Reads checkpoints this
project wrote (safetensors, no pickle).

Usage: python baselines/pretrain_small/reward_by_action.py runs/pretrain_medium/{atc,counts}-s* [--split train]
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from collections import defaultdict
from pathlib import Path

import numpy as np
import torch

GROUPS = ("forward, moved", "forward, blocked", "turn", "look, view changed", "look, at the pitch limit")
"""What a step did (the frame it arrived at is grouped by it)."""
PITCH = ("pitch at the limit", "pitch off the limit")
"""Where the camera's pitch is once the step is done, whatever the action."""


def load_model(run: Path):
    """(method name, image size, the run's SimCLR model as its last checkpoint left it), or None
    without one."""
    from crl_bench.checkpoint import load_state
    from crl_bench.diagnostics import simclr_model
    from crl_bench.methods import method_class
    from crl_bench.profiles import PretrainConfig

    state, meta = load_state(run / "checkpoint" / "state.safetensors")
    names = {f.name for f in dataclasses.fields(PretrainConfig)}
    cfg = PretrainConfig(**{k: v for k, v in meta["config"].items() if k in names}).replace(device="cpu")
    method = method_class(cfg.method)(cfg, torch.device("cpu"))
    for k, m in method.modules().items():
        m.load_state_dict(state["method"][k])
    model = simclr_model(method)
    return (cfg.method, cfg.image_size, model.eval()) if model is not None else None


def walk(image_size: int, split: str, houses: int, steps: int, seed: int) -> tuple[np.ndarray, list[tuple[str, str]]]:
    """uint8 arrived frames (houses * steps, S, S, 3) of a uniform non-STOP random walk, and the
    (GROUPS, PITCH, house) groups of each step. Same arguments, same walk."""
    import gymnasium as gym

    import crl_bench.tasks  # noqa: F401  (registers the tasks)
    from crl_bench.embodiment import ACTION_NAMES

    rng = np.random.default_rng(seed)
    frames, groups = [], []
    for h in range(houses):
        env = gym.make("CRL-Explore-v0", split=split, house_indices=[h], image_size=image_size,
                       max_episode_steps=steps + 1, torch_threads=None)
        try:
            obs, _ = env.reset(seed=int(seed * 1000 + h))
            prev = obs["rgb"][0].cpu().numpy()
            for a in rng.integers(1, 6, size=steps):
                obs, _, _, _, info = env.step(int(a))
                cur = obs["rgb"][0].cpu().numpy()
                name, same = ACTION_NAMES[int(a)], bool((cur == prev).all())
                if name == "MOVE_FORWARD":
                    did = "forward, blocked" if bool(info["blocked"][0]) else "forward, moved"
                elif name.startswith("TURN"):
                    did = "turn"
                else:
                    did = "look, at the pitch limit" if same else "look, view changed"
                groups.append((did, PITCH[0] if bool(info["pitch_at_limit"][0]) else PITCH[1], h))
                frames.append(cur)
                prev = cur
        finally:
            env.close()
    return np.stack(frames), groups


@torch.no_grad()
def rewards(model, frames: np.ndarray, draws: int, seed: int, chunk: int = 256) -> np.ndarray:
    """Per frame, the raw CRL reward averaged over ``draws`` augmentation draws."""
    from crl_bench.augment import frames_to_float_chw

    model.generator = torch.Generator().manual_seed(seed)
    x = torch.from_numpy(frames)
    per = [torch.cat([model.view_dissimilarity(frames_to_float_chw(x[k: k + chunk])) for k in range(0, len(x), chunk)])
           for _ in range(draws)]
    return torch.stack(per).mean(dim=0).numpy()


DIFFS = {"turn - forward, moved": ("turn", "forward, moved"),
         "look, at the limit - forward, moved": ("look, at the pitch limit", "forward, moved"),
         "forward, blocked - moved": ("forward, blocked", "forward, moved"),
         "pitch at - off the limit": PITCH}
"""Differences reported (name: (group, minus group))."""


def house_means(r: np.ndarray, groups: list[tuple[str, str, int]]) -> np.ndarray:
    """(houses, columns) mean reward of each group of GROUPS and PITCH, then each of DIFFS, per house
    (NaN where a house has no step of a group)."""
    did, pitch, house = (np.array(c) for c in zip(*groups))
    out = []
    for h in np.unique(house):
        col = {}
        for labels, keys in ((did, GROUPS), (pitch, PITCH)):
            for k in keys:
                sel = (house == h) & (labels == k)
                col[k] = float(r[sel].mean()) if sel.any() else np.nan
        col.update({name: col[a] - col[b] for name, (a, b) in DIFFS.items()})
        out.append([col[k] for k in (*GROUPS, *PITCH, *DIFFS)])
    return np.array(out)


def _cell(xs) -> str:
    """``mean (SE)`` of the non-NaN values (``crl_bench.bootstrap.mean_se``); "–" for none, and for
    the SE of one value."""
    from crl_bench.bootstrap import mean_se

    xs = [x for x in xs if x == x]
    if not xs:
        return "–"
    st = mean_se(xs)
    return f"{st['mean']:.4f} ({'–' if st['n'] < 2 else format(st['se'], '.4f')})"


def main(argv: list[str] | None = None) -> str:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("runs", nargs="+", type=Path)
    p.add_argument("--split", default="pretrain", help="the walk's houses: the split's first --houses")
    p.add_argument("--houses", type=int, default=6)
    p.add_argument("--steps", type=int, default=200, help="random-walk steps per house")
    p.add_argument("--draws", type=int, default=4, help="augmentation draws averaged per frame")
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args(argv)
    torch.set_num_threads(1)
    walks: dict[int, tuple[np.ndarray, list[tuple[str, str, int]]]] = {}
    by_method: dict[str, list[np.ndarray]] = defaultdict(list)
    for run in args.runs:
        loaded = load_model(run)
        if loaded is None:
            print(f"skipped (no SimCLR model): {run}", file=sys.stderr)
            continue
        method, size, model = loaded
        if size not in walks:  # one walk per image size, the same for every run
            walks[size] = walk(size, args.split, args.houses, args.steps, args.seed)
        frames, groups = walks[size]
        per_house = house_means(rewards(model, frames, args.draws, args.seed), groups)
        print(f"{run} ({method}): " + ", ".join(f"{k} {v:.4f}" for k, v in
                                                 zip((*GROUPS, *PITCH, *DIFFS), np.nanmean(per_house, 0))),
              file=sys.stderr, flush=True)
        by_method[method].append(per_house)
    if not by_method:
        raise ValueError(f"none of {', '.join(map(str, args.runs))} has a SimCLR model (crl, random, counts, atc)")
    counts = {k: sum(k in x for x in groups) for k in GROUPS + PITCH}  # the (last) walk's steps
    head = " | ".join(f"{k} (n={counts[k]})" for k in GROUPS + PITCH)
    lines = [f"| method | runs | {head} | " + " | ".join(DIFFS) + " |",
             "|---|---:|" + "---:|" * (len(GROUPS) + len(PITCH) + len(DIFFS))]
    for method, per in sorted(by_method.items()):
        mean_runs = np.nanmean(np.stack(per), axis=0)  # (houses, columns): each house over the runs
        cells = [_cell(mean_runs[:, j]) for j in range(mean_runs.shape[1])]
        lines.append(f"| {method} | {len(per)} | " + " | ".join(cells) + " |")
    houses = len({x[2] for x in groups})
    return "\n".join(lines) + f"\n\nmean (standard error over the {houses} houses of the walk; n: steps of the walk)\n"


if __name__ == "__main__":
    print(main())
