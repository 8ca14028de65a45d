"""Behaviour cloning and DAgger for the Seq2Seq agent (VLN-CE's ``DaggerTrainer``), with resume.

One loop serves both learners (:class:`crl_bench.il.config.ILConfig`): iteration ``i`` collects
episodes with the oracle's action executed with probability ``beta_i`` (:func:`dagger_beta`; BC
runs the single iteration ``beta = 1``: teacher forcing), labels every step with the oracle's
action, appends them to the data of all earlier iterations (DAgger's aggregation) and trains
``num_epochs`` passes over the whole aggregate with inflection-weighted cross-entropy, continuing
from the previous iteration's weights (as VLN-CE).

Checkpoints (``run_dir/checkpoint/state.safetensors``, atomic, :func:`crl_bench.checkpoint.save_state`)
hold the policy, the optimiser, the aggregated data (features, or ``scratch``'s frames) and the
position in the loop, after each collection and each epoch (the policy's feature standardisation,
set from iteration 0's data when ``cfg.normalize_features``, is part of its state);
``train(resume=True)`` continues from there and reaches the same weights as an uninterrupted run
(the minibatch order and the coin flips are drawn from generators seeded by ``(seed, iteration,
epoch)``, not from a running stream).
"""

from __future__ import annotations

import csv
import dataclasses
from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F

from crl_bench.checkpoint import load_state, save_state
from crl_bench.il.config import ILConfig
from crl_bench.il.data import Episode, collect_episode, dagger_beta, episodes_from_state, episodes_to_state, pad_batch
from crl_bench.il.seq2seq import Seq2SeqPolicy

__all__ = ["ILTrainer", "Collector", "build_policy", "env_collector", "cached_collector", "imitation_loss"]

Collector = Callable[[Seq2SeqPolicy, float, np.random.Generator], list[Episode]]
"""``collect(policy, beta, rng) -> episodes`` of one iteration (:func:`env_collector`, or a fake)."""


def build_policy(cfg: ILConfig, feature_dim: int, goal: str | None, vocab_size: int = 0,
                 pixel_encoder: torch.nn.Module | None = None) -> Seq2SeqPolicy:
    """A fresh Seq2Seq policy with ``cfg``'s sizes, its weights drawn from ``cfg.seed``;
    ``pixel_encoder``: a trainable encoder it encodes frames with (``scratch``; its own weights
    as given), trained with it."""
    torch.manual_seed(cfg.seed)
    return Seq2SeqPolicy(feature_dim, goal, vocab_size=vocab_size, hidden_size=cfg.hidden_size,
                         rnn_type=cfg.rnn_type, visual_size=cfg.visual_size, embed_size=cfg.embed_size,
                         instruction_size=cfg.instruction_size, action_embed_size=cfg.action_embed_size,
                         goal_embed_size=cfg.goal_embed_size, pixel_encoder=pixel_encoder)


def env_collector(env, encoder, episode_indices: list[int], max_steps: int, seed: int = 0,
                  per_iteration: int | None = None, first_all: bool = False) -> Collector:
    """A collector walking ``episode_indices`` of a single-env task (:func:`collect_episode`), or
    with ``per_iteration``, a draw of that many of them (distinct, from the iteration's ``rng``
    before its coin flips, walked in index order so consecutive episodes share houses; with
    ``first_all``, all of them where ``beta == 1``: ``ILConfig.first_iteration_all``)."""
    encoder.eval()

    def collect(policy: Seq2SeqPolicy, beta: float, rng: np.random.Generator) -> list[Episode]:
        todo = _draw(episode_indices, per_iteration, rng, beta, first_all)
        policy.eval()
        try:
            return [collect_episode(env, k, encoder, policy, beta, rng, max_steps, seed) for k in todo]
        finally:
            policy.train()

    return collect


def _draw(episode_indices: list[int], per_iteration: int | None, rng: np.random.Generator, beta: float = 0.0,
          first_all: bool = False) -> list[int]:
    """The episodes an iteration collects: a seeded draw of ``per_iteration`` of them (all: None, or
    ``first_all`` where the oracle acts alone, ``beta == 1``), in index order."""
    todo = list(episode_indices)
    if first_all and beta >= 1.0:
        return todo
    if per_iteration is not None and per_iteration < len(todo):
        todo = sorted(int(k) for k in rng.choice(todo, per_iteration, replace=False))
    return todo


def cached_collector(cache, encoder, episode_indices: list[int], per_iteration: int | None, live: Collector,
                     batch_frames: int = 256, chunk_episodes: int = 64, progress: bool = False,
                     first_all: bool = False) -> Collector:
    """:func:`env_collector`'s episodes, from a :class:`crl_bench.il.walks.WalkCache` wherever the
    oracle acts alone (``beta == 1``: BC, DAgger's iteration 0): the same draw of episodes from
    ``rng``, their cached walks (rendered once, when missing) encoded ``batch_frames`` frames at a
    time, ``chunk_episodes`` walks in memory at once (``first_all``: all of them). Iterations with
    ``beta < 1`` call ``live``."""
    from crl_bench.il.walks import encode_walks

    encoder.eval()

    def collect(policy: Seq2SeqPolicy, beta: float, rng: np.random.Generator) -> list[Episode]:
        if beta < 1.0:
            return live(policy, beta, rng)
        todo = _draw(episode_indices, per_iteration, rng, beta, first_all)
        cache.ensure(todo, progress=progress)
        out: list[Episode] = []
        for s in range(0, len(todo), chunk_episodes):
            walks = [cache.read(k) for k in todo[s:s + chunk_episodes]]
            out.extend(encode_walks(walks, encoder, policy.none_action, batch_frames))
        return out

    return collect


def imitation_loss(logits: torch.Tensor, batch: dict) -> tuple[torch.Tensor, torch.Tensor]:
    """VLN-CE's loss: per episode, the inflection-weighted mean cross-entropy of its steps, then the
    mean over episodes. Returns ``(loss, accuracy)``, accuracy unweighted over the real steps."""
    labels, weights = batch["labels"], batch["weights"]
    ce = F.cross_entropy(logits.flatten(0, 1), labels.flatten(), reduction="none").view_as(weights)
    loss = ((ce * weights).sum(0) / weights.sum(0)).mean()
    mask = weights > 0
    accuracy = (logits.argmax(-1) == labels)[mask].float().mean()
    return loss, accuracy


class ILTrainer:
    """Trains ``policy`` by BC or DAgger on the episodes ``collect`` returns (module docstring)."""

    def __init__(self, cfg: ILConfig, policy: Seq2SeqPolicy, collect: Collector, run_dir: str | Path):
        self.cfg, self.policy, self.collect = cfg, policy, collect
        self.run_dir = Path(run_dir)
        self.optimizer = torch.optim.Adam(policy.parameters(), lr=cfg.lr)
        self.episodes: list[Episode] = []
        self.iteration, self.epoch, self.collected = 0, 0, False
        """Position in the loop: the current iteration, its next epoch, whether its data is in."""

    @property
    def checkpoint_path(self) -> Path:
        """The atomic resume state."""
        return self.run_dir / "checkpoint" / "state.safetensors"

    def train(self, resume: bool = False, stop_after: int | None = None) -> list[dict]:
        """Run all iterations (or stop after ``stop_after`` epochs, to simulate a kill); returns
        the per-epoch logs of this call (also appended to ``run_dir/metrics.csv``). Writes the final
        weights to ``run_dir/policy.safetensors``."""
        self.run_dir.mkdir(parents=True, exist_ok=True)
        if resume and self.checkpoint_path.is_file():
            self._load()
        logs: list[dict] = []
        while self.iteration < self.cfg.num_iterations:
            beta = 1.0 if self.cfg.learner == "bc" else dagger_beta(self.iteration, self.cfg.beta_base)
            if not self.collected:
                rng = np.random.default_rng([self.cfg.seed, self.iteration])
                self.episodes.extend(self.collect(self.policy, beta, rng))
                if self.iteration == 0:
                    self._set_feature_stats()
                self.collected = True
                self._save()
            while self.epoch < self.cfg.num_epochs:
                if stop_after is not None and len(logs) >= stop_after:
                    return logs
                logs.append(self._train_epoch(beta))
                self.epoch += 1
                self._save()
            self.iteration, self.epoch, self.collected = self.iteration + 1, 0, False
            self._save()
        save_state(self.run_dir / "policy.safetensors", {"policy": self.policy.state_dict()},
                   {"config": dataclasses.asdict(self.cfg)})
        return logs

    def _set_feature_stats(self) -> None:
        """Standardise frozen features with the statistics of iteration 0's data (``normalize_features``;
        frames of a ``pixel_encoder`` policy are left to it). Image goals share them (same encoder)."""
        if not self.cfg.normalize_features or self.policy.pixel_encoder is not None or not self.episodes:
            return
        self.policy.set_feature_stats(torch.cat([e.features for e in self.episodes]))

    def _train_epoch(self, beta: float) -> dict:
        cfg = self.cfg
        gen = torch.Generator().manual_seed(cfg.seed * 1_000_003 + self.iteration * 1_009 + self.epoch)
        order = torch.randperm(len(self.episodes), generator=gen).tolist()
        losses, accs, sizes = [], [], []
        self.policy.train()
        for start in range(0, len(order), cfg.batch_size):
            batch = pad_batch([self.episodes[i] for i in order[start:start + cfg.batch_size]], cfg.inflection_weight)
            logits = self.policy(batch["features"], batch["goal"], batch["prev_actions"], batch["lengths"])
            loss, acc = imitation_loss(logits, batch)
            if not torch.isfinite(loss):
                raise RuntimeError(f"non-finite imitation loss at iteration {self.iteration}, epoch {self.epoch}")
            self.optimizer.zero_grad()
            loss.backward()
            self.optimizer.step()
            losses.append(float(loss.detach()))
            accs.append(float(acc))
            sizes.append(int(batch["lengths"].sum()))
        log = {"iteration": self.iteration, "epoch": self.epoch, "beta": beta, "episodes": len(self.episodes),
               "steps": int(sum(len(e) for e in self.episodes)), "loss": float(np.mean(losses)),
               "accuracy": float(np.average(accs, weights=sizes))}
        self._append_log(log)
        return log

    def _append_log(self, log: dict) -> None:
        path = self.run_dir / "metrics.csv"
        new = not path.is_file()
        with open(path, "a", newline="") as f:
            w = csv.DictWriter(f, fieldnames=list(log))
            if new:
                w.writeheader()
            w.writerow(log)

    def _save(self) -> None:
        save_state(self.checkpoint_path,
                   {"policy": self.policy.state_dict(), "optimizer": self.optimizer.state_dict(),
                    "data": episodes_to_state(self.episodes)},
                   {"iteration": self.iteration, "epoch": self.epoch, "collected": self.collected,
                    "config": dataclasses.asdict(self.cfg)})

    def _load(self) -> None:
        state, meta = load_state(self.checkpoint_path)
        if self.cfg.differences(meta.get("config") or {}):
            raise ValueError(f"{self.checkpoint_path} was written with another config; "
                             "resume with the same ILConfig or start a new run directory")
        self.policy.load_state_dict(state["policy"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.episodes = episodes_from_state(state["data"])
        self.iteration, self.epoch, self.collected = meta["iteration"], meta["epoch"], meta["collected"]
