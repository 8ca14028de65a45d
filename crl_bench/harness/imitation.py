"""Imitation-learning cells of ``crl-bench run --learner bc|dagger`` (the paper's Table 2).

A cell is ``(method, task, learner, seed)``; its directory ``cells/<method>/<task>-<learner>/seed<k>/``
holds the :class:`~crl_bench.il.trainer.ILTrainer`'s run (``checkpoint/``, ``metrics.csv``: a killed
cell resumes exactly), ``policy.safetensors``, ``episodes_<split>.jsonl`` per evaluation split
(:func:`eval_splits`) and ``cell.json`` (its metrics per split, ``train_s`` and ``wall_s``: the
seconds of training, and of the whole cell, in the call that finished it; a cell with one is
finished and skipped). The frozen encoder is any method's checkpoint, or ``scratch``'s (a freshly
initialised encoder of the pretraining profile's architecture, seeded by the cell's seed, trained
end to end with the policy by the imitation loss: the paper's "From Scratch"
row; its episodes keep frames instead of features, :class:`crl_bench.il.seq2seq.RawFrames`), or
one of the controls:

- ``random-init``: a frozen freshly initialised encoder of the pretraining profile's architecture
  (seeded by the cell's seed), as the probes' floor;
- ``blind``: the policy trained and evaluated with its visual features zeroed (does vision matter?);
- ``random-agent``: no training, uniform random actions (``cells/random-agent/<task>/seed<k>/``,
  learner ``none``);
- ``room-oracle`` (the instruction tasks): no training, the oracle until it first stands in the
  goal object's room, then STOP (``cells/room-oracle/<task>/seed<k>/``, learner ``none``): what
  knowing the goal room, and nothing of the object, scores.

Every trained InstructionNav cell (``blind`` aside; unless ``shuffled_control`` is off) is also
evaluated with *shuffled* instructions (does the wording matter?): the evaluated episode at
position ``j`` of a split gets the instruction of the one at ``(j + n // 2) % n`` (deterministic;
never its own when ``n >= 2``), logged in ``episodes_<split>-shuffled.jsonl`` and reported as the
row ``<method> (shuffled)``.
"""

from __future__ import annotations

import gc
import json
import time
from dataclasses import asdict
from pathlib import Path

import numpy as np
import torch
import torch.nn as nn

from crl_bench.checkpoint import CheckpointError, load_encoder, load_state
from crl_bench.files import atomic_write_bytes, exclusive, load_json
from crl_bench.il.config import ILConfig

__all__ = ["SCRATCH", "RANDOM_INIT", "BLIND", "RANDOM_AGENT", "ROOM_ORACLE", "AGENT_CONTROLS", "IL_CONTROLS",
           "SHUFFLED", "ZeroEncoder", "ShuffledInstructionAgent", "eval_splits", "eval_indices", "cell_dir_of",
           "run_il_cell"]

SCRATCH = "scratch"
"""The row whose encoder is trained end to end with the policy (not frozen)."""
RANDOM_INIT = "random-init"
"""Control row: a frozen freshly initialised encoder."""
BLIND = "blind"
"""Control row: visual features zeroed."""
RANDOM_AGENT = "random-agent"
"""Control row: uniform random actions, no training."""
ROOM_ORACLE = "room-oracle"
"""Control row of the instruction tasks: the oracle, stopping as soon as it stands in the goal
object's room (:class:`~crl_bench.harness.evaluate.RoomOracleAgent`), no training."""
AGENT_CONTROLS = (RANDOM_AGENT, ROOM_ORACLE)
"""The controls that are an agent, not a learner (no encoder, no training; learner ``none``)."""
IL_CONTROLS = (RANDOM_INIT, BLIND, RANDOM_AGENT, ROOM_ORACLE)
"""The methods only the imitation learners take."""
SHUFFLED = "shuffled"
"""Suffix of the shuffled-instruction evaluation (``episodes_<split>-shuffled.jsonl``, ``cell.json``'s key)."""
NO_LEARNER = "none"
"""The learner of an agent control's cell (``random-agent``, ``room-oracle``)."""


class ZeroEncoder(nn.Module):
    """The ``blind`` control's encoder: features of ``feature_dim`` zeros, whatever the image."""

    def __init__(self, feature_dim: int):
        super().__init__()
        self.feature_dim = int(feature_dim)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x.new_zeros(x.shape[0], self.feature_dim)


class ShuffledInstructionAgent:
    """Wraps an instruction agent: episode ``j`` of the evaluation order is acted on with
    ``donors[j]`` ((token ids, length)) in place of its own instruction."""

    def __init__(self, agent, donors: list[tuple[np.ndarray, int]]):
        self.agent, self.donors, self.episode = agent, donors, -1

    def reset(self) -> None:
        """Start the next episode of the evaluation order."""
        self.episode += 1
        self.agent.reset()

    def act(self, observations: dict) -> int:
        """The wrapped agent's action on the observations with the donor's instruction."""
        ids, n = self.donors[self.episode]
        return self.agent.act({**observations, "instruction": ids, "instruction_length": np.array([n])})


def eval_splits(task: str) -> tuple[str, ...]:
    """The evaluation splits of an imitation cell: InstructionNav's ``val_seen`` and ``val_unseen``,
    else the downstream cells' ``eval_split`` (``test``)."""
    from crl_bench.profiles import DownstreamConfig
    from crl_bench.registry import task_class

    return getattr(task_class(task), "IL_EVAL_SPLITS", None) or (DownstreamConfig.eval_split,)


def cell_splits(cfg: ILConfig) -> tuple[str, ...]:
    """The splits a cell of ``cfg`` evaluates: ``cfg.eval_split`` alone, else every one of
    :func:`eval_splits`; ValueError naming the valid ones for a split the task does not evaluate on."""
    splits = eval_splits(cfg.task)
    if cfg.eval_split is None:
        return splits
    if cfg.eval_split not in splits:
        raise ValueError(f"eval_split {cfg.eval_split!r} is not an evaluation split of {cfg.task}; "
                         f"valid: {', '.join(splits)} (or None for all)")
    return (cfg.eval_split,)


def eval_indices(cfg: ILConfig, split: str) -> list[int]:
    """The fixed episodes of ``split`` a cell evaluates (``cfg.eval_max_distance``, ``cfg.eval_episodes``)."""
    from crl_bench.envs.episodes import load_episodes

    eps = load_episodes(cfg.task, split)
    idx = [i for i, e in enumerate(eps)
           if cfg.eval_max_distance is None or e.start_geodesic_distance <= cfg.eval_max_distance]
    return idx if cfg.eval_episodes is None else idx[: cfg.eval_episodes]


def shuffled_donors(task: str, split: str, indices: list[int]) -> list[tuple[np.ndarray, int]]:
    """The instruction each evaluated episode of ``task`` gets in the shuffled control (module docstring)."""
    from crl_bench.envs.episodes import load_episodes
    from crl_bench.registry import task_class

    if len(indices) < 2:
        raise ValueError("the shuffled-instruction control needs at least 2 evaluation episodes per split")
    cls = task_class(task)
    eps, vocab, n = load_episodes(task, split), cls.vocabulary(), len(indices)
    return [vocab.encode(eps[indices[(j + n // 2) % n]].goal["instruction"], cls.MAX_TOKENS) for j in range(n)]


def cell_dir_of(out: Path, method: str, task: str, learner: str, seed: int) -> Path:
    """``<out>/cells/<method>/<task>-<learner>/seed<k>`` (an agent control: ``<task>``)."""
    leaf = task if method in AGENT_CONTROLS else f"{task}-{learner}"
    return Path(out) / "cells" / method / leaf / f"seed{seed}"


def cell_encoder(method: str, encoder_dir: Path | None, architecture: str, image_size: int, seed: int):
    """(frozen encoder, description) of a cell: the checkpoint, or a control's (module docstring);
    ``scratch``: (:class:`~crl_bench.il.seq2seq.RawFrames`, description): the collector keeps frames."""
    from crl_bench.il.seq2seq import RawFrames
    from crl_bench.models.encoders import make_encoder
    from crl_bench.probes.run import random_init_encoder

    if method == SCRATCH:
        return RawFrames(), f"{architecture} trained end to end from random init, seed {seed}"
    if method == RANDOM_INIT:
        return random_init_encoder(architecture, image_size, seed), f"{architecture} random init, seed {seed}"
    if method == BLIND:
        return ZeroEncoder(make_encoder(architecture, image_size).feature_dim), f"zeros ({architecture} size)"
    encoder, manifest = load_encoder(encoder_dir)
    if manifest["input_size"] != image_size:
        raise CheckpointError(f"encoder {encoder_dir} was trained on {manifest['input_size']}px images but the "
                              f"imitation cells run at {image_size}px: pretrain with the same profile or pass "
                              "--image-size")
    for p in encoder.parameters():
        p.requires_grad_(False)
    return encoder.eval(), str(encoder_dir)


def _evaluate(cfg: ILConfig, agent, split: str, indices: list[int], progress: bool, path: Path) -> dict:
    """Play ``indices`` of ``split`` with ``agent`` (an agent, or a class or function making one from
    the env), write the records to ``path`` and return their summary."""
    from crl_bench.harness.evaluate import evaluate, make_eval_env, summarize, write_records

    env = make_eval_env(cfg.task, split, image_size=cfg.image_size, max_episode_steps=cfg.max_episode_steps)
    try:
        agent = agent(env) if isinstance(agent, type) or not hasattr(agent, "act") else agent
        records = evaluate(env, agent, indices, seed=cfg.seed, progress=progress)
    finally:
        env.close()
    write_records(records, path)
    return {"episodes": len(records), **summarize(records)}


class _LazyEnv:
    """An env made on first use (a BC cell whose walks are all cached never loads a house)."""

    def __init__(self, make):
        self._make, self._env = make, None

    def __getattr__(self, name):
        if self._env is None:
            self._env = self._make()
        return getattr(self._env, name)

    def close(self) -> None:
        """Close the env if it was made."""
        if self._env is not None:
            self._env.close()


def _train(cfg: ILConfig, policy, encoder, cell_dir: Path, walks_dir: Path | None = None,
           progress: bool = False) -> None:
    from crl_bench.envs.episodes import load_episodes
    from crl_bench.harness.evaluate import make_eval_env
    from crl_bench.il.trainer import ILTrainer, cached_collector, env_collector
    from crl_bench.il.walks import WalkCache
    from crl_bench.registry import task_class

    def make():
        return make_eval_env(cfg.task, "train", image_size=cfg.image_size, max_episode_steps=cfg.max_episode_steps)

    env = _LazyEnv(make)
    cache = None
    freeze = gc.get_freeze_count() == 0  # house loads gc.collect(): keep the models out of it (as evaluate)
    if freeze:
        gc.freeze()
    try:
        indices = list(range(len(load_episodes(cfg.task, "train"))))
        collect = env_collector(env, encoder, indices, cfg.max_episode_steps, cfg.seed, cfg.episodes_per_iteration,
                                cfg.first_iteration_all)
        if walks_dir is not None:
            cache = WalkCache(walks_dir, cfg.task, "train", cfg.image_size, cfg.max_episode_steps, make,
                              task_class(cfg.task).GOAL_KEY)
            collect = cached_collector(cache, encoder, indices, cfg.episodes_per_iteration, collect,
                                       progress=progress, first_all=cfg.first_iteration_all)
        ILTrainer(cfg, policy, collect, cell_dir).train(resume=True)
    finally:
        if freeze:
            gc.unfreeze()
        if cache is not None:
            cache.close()
        env.close()


def _finished_cell(cfg: ILConfig, cell_dir: Path) -> dict | None:
    """A finished cell's ``cell.json`` (None when unfinished); an error when it has another config."""
    from crl_bench.harness.evaluate import redo_fix

    done = cell_dir / "cell.json"
    if not done.exists():
        return None
    finished = load_json(done, redo_fix(cell_dir))
    stale = cfg.differences(finished.get("config") or {})
    if stale:
        raise ValueError(f"{cell_dir} was finished with another config ({', '.join(stale)} differ); "
                         f"{redo_fix(cell_dir)}, or give another --out")
    return finished


def run_il_cell(cfg: ILConfig, method: str, encoder_dir: Path | None, cell_dir: Path, architecture: str,
                progress: bool = True, walks_dir: Path | None = None, wait: bool = True) -> dict | None:
    """Train (resuming if interrupted) and evaluate one imitation cell; returns its ``cell.json``.

    A cell is worked on by one process at a time (a lock in its directory: two ``crl-bench run``
    processes sharing an output directory never train the same cell at once). One that finds it
    held waits, or with ``wait=False`` returns None at once (the caller comes back to it later).

    Args:
        cfg: the cell's settings (task, learner, seed included).
        method: the encoder's method, or a control of :data:`IL_CONTROLS`.
        encoder_dir: the encoder checkpoint (None for the controls).
        cell_dir: the cell's directory (:func:`cell_dir_of`).
        architecture: the encoder architecture of ``scratch`` and the controls (the pretraining profile's).
        progress: progress bars.
        walks_dir: the shared cache of the oracle's walks (:mod:`crl_bench.il.walks`) BC and DAgger's
            iteration 0 encode instead of walking the episodes again (``crl-bench run``:
            ``<out>/il_walks``); None walks them live.
        wait: wait for a cell another process holds (False: return None).
    """
    cell_dir = Path(cell_dir)
    finished = _finished_cell(cfg, cell_dir)
    if finished is not None:
        return finished
    with exclusive(cell_dir / ".lock", f"the imitation cell {cell_dir}", wait=wait) as held:
        if not held:
            return None
        finished = _finished_cell(cfg, cell_dir)  # another process may have finished it meanwhile
        if finished is not None:
            return finished
        return _run_il_cell(cfg, method, encoder_dir, cell_dir, architecture, progress, walks_dir)


def _run_il_cell(cfg: ILConfig, method: str, encoder_dir: Path | None, cell_dir: Path, architecture: str,
                 progress: bool, walks_dir: Path | None) -> dict:
    """:func:`run_il_cell`'s work, under the cell's lock."""
    from crl_bench.harness.evaluate import RandomAgent, RoomOracleAgent, redo_fix
    from crl_bench.il.agent import Seq2SeqAgent
    from crl_bench.il.trainer import build_policy
    from crl_bench.pretrain import set_learner_threads
    from crl_bench.registry import task_class

    done = cell_dir / "cell.json"
    start = time.perf_counter()
    set_learner_threads()
    cell_dir.mkdir(parents=True, exist_ok=True)
    splits, shuffled, source, train_s = {}, {}, None, None
    learner = NO_LEARNER if method in AGENT_CONTROLS else cfg.learner
    if method in AGENT_CONTROLS:
        if method == ROOM_ORACLE and task_class(cfg.task).GOAL_KEY != "instruction":
            raise ValueError(f"{ROOM_ORACLE} is a control of the instruction tasks (its goal room is the named "
                             f"object's), not of {cfg.task}")
        for split in cell_splits(cfg):
            agent = RandomAgent(seed=cfg.seed) if method == RANDOM_AGENT else RoomOracleAgent
            splits[split] = _evaluate(cfg, agent, split, eval_indices(cfg, split), progress,
                                      cell_dir / f"episodes_{split}.jsonl")
    else:
        encoder, source = cell_encoder(method, encoder_dir, architecture, cfg.image_size, cfg.seed)
        goal = task_class(cfg.task).GOAL_KEY
        vocab = 0
        if goal == "instruction":
            vocab = len(task_class(cfg.task).vocabulary())
        pixel_encoder = None
        if method == SCRATCH:
            from crl_bench.probes.run import random_init_encoder

            pixel_encoder = random_init_encoder(architecture, cfg.image_size, cfg.seed).train()
        feature_dim = (pixel_encoder or encoder).feature_dim
        policy = build_policy(cfg, feature_dim, goal, vocab_size=vocab, pixel_encoder=pixel_encoder)
        policy_path = cell_dir / "policy.safetensors"
        if not policy_path.is_file():
            _train(cfg, policy, encoder, cell_dir, walks_dir, progress)
            train_s = round(time.perf_counter() - start, 1)
        else:
            try:
                policy.load_state_dict(load_state(policy_path)[0]["policy"])
            except (CheckpointError, KeyError, RuntimeError) as e:
                raise CheckpointError(f"{policy_path} is not this cell's policy ({e}); {redo_fix(cell_dir)}") from None
        for split in cell_splits(cfg):
            idx = eval_indices(cfg, split)
            splits[split] = _evaluate(cfg, Seq2SeqAgent(policy, encoder), split, idx, progress,
                                      cell_dir / f"episodes_{split}.jsonl")
            if goal == "instruction" and method != BLIND and cfg.shuffled_control:
                agent = ShuffledInstructionAgent(Seq2SeqAgent(policy, encoder), shuffled_donors(cfg.task, split, idx))
                shuffled[split] = _evaluate(cfg, agent, split, idx, progress,
                                            cell_dir / f"episodes_{split}-{SHUFFLED}.jsonl")
    results = {"method": method, "task": cfg.task, "learner": learner, "seed": cfg.seed, "encoder": source,
               "splits": splits, **({SHUFFLED: shuffled} if shuffled else {}),
               "config": asdict(cfg), "train_s": train_s, "wall_s": round(time.perf_counter() - start, 1)}
    atomic_write_bytes(done, json.dumps(results, indent=2).encode())
    return results
