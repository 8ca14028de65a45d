"""PPO with an LSTM policy over batched envs, shared by pretraining and downstream training.

One update, as :meth:`PPOTrainer.train` reads top to bottom:

1. **collect** ``rollout_steps`` steps from every env (:meth:`PPOTrainer.collect`); the rewards come
   from a pluggable source (:mod:`crl_bench.rl.rewards`: the task's reward, a method's intrinsic
   reward per step, or per rollout);
2. **represent**: queue the method's representation update on the rollout's frames (and the
   diagnostics' reward columns) on the representation lane (:mod:`crl_bench.rl.lane`): with
   ``overlap`` a second thread runs it beside the PPO update and the next collection, with the same
   numbers as inline;
3. **learn**: GAE with bootstrap on truncation, PPO epochs over minibatches of whole env sequences
   (:meth:`PPOTrainer.update_policy`; the math lives in :mod:`crl_bench.rl.ppo_math`);
4. **log** the update's row in ``metrics.csv``, and **checkpoint** atomically every
   ``checkpoint_every`` updates (:mod:`crl_bench.rl.checkpointing`). ``resume=True`` continues from
   the last checkpoint exactly as an uninterrupted run would (the checkpoint holds the envs' states
   and the rollout's carried inputs too: :mod:`crl_bench.rl.resume`).

What pretraining adds (the method, its diagnostics, warm-up steps, whether the lane may run in a
thread) comes in a :class:`Pretraining` (:func:`crl_bench.rl.pretraining.pretraining_trainer` builds
one from a :class:`~crl_bench.profiles.PretrainConfig`). Under ``torchrun``
(:mod:`crl_bench.rl.distributed`) each worker collects from its own envs, gradients are averaged
over workers (DD-PPO), frames count over all workers, and only rank 0 writes files.
"""

from __future__ import annotations

import json
import math
import os
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Protocol

import torch
from torch import nn
from tqdm import tqdm

from crl_bench import tracking
from crl_bench.diagnostics import RewardColumns, RolloutDiagnostics
from crl_bench.embodiment import ACTION_NAMES
from crl_bench.models.policy import ActorCritic
from crl_bench.rl import distributed
from crl_bench.rl.checkpointing import CHECKPOINT, Checkpoints, TrainingState
from crl_bench.rl.config import PPOConfig
from crl_bench.rl.lane import RepresentationLane
from crl_bench.rl.ppo_math import IntrinsicRewardScaler, ppo_losses
from crl_bench.rl.rewards import EnvReward, RewardSource, arrived_frames
from crl_bench.rl.run_log import append_row, keep_rows_through
from crl_bench.rl.storage import RolloutStorage, obs_spec_from_batch

__all__ = ["CHECKPOINT", "Method", "NonFiniteError", "PPOTrainer", "Pretraining", "resolve_device"]

EPISODE_LOG_NAMES = {"episode_len": "length"}
"""``info["episode"]`` keys (ManiSkill's names) logged under another name (``episode_length``)."""
POSTFIX = ("fps", "reward", "contrastive_loss", "episode_endpoint_tiles", "episode_softspl")
"""Columns the progress bar shows."""


class Method(Protocol):
    """What the trainer asks of a pretraining method (:class:`crl_bench.methods.base.Method` is one):
    a representation update on the rollout's frames, and its weights, optimisers, generator and other
    state for the checkpoint (its intrinsic reward is the reward source's business)."""

    generator: torch.Generator

    def update(self, frames: torch.Tensor, dones: torch.Tensor) -> dict[str, float]: ...

    def modules(self) -> dict[str, nn.Module]: ...

    def optimizers(self) -> dict[str, torch.optim.Optimizer]: ...

    def extra_state(self) -> dict: ...

    def load_extra_state(self, state: dict) -> None: ...


@dataclass
class Pretraining:
    """What pretraining adds to the PPO loop."""

    method: Method
    """Trains its representation on each rollout's frames (on the representation lane)."""
    columns: RewardColumns | None = None
    """The diagnostics' reward columns (and, when set, the rollout's action and frame diagnostics)."""
    overlap: bool = False
    """The representation lane runs in a second thread (only where nothing else reads the model)."""
    warmup_steps: int = 0
    """Random-agent steps before the first rollout whose frames the method observes (RND's
    observation statistics; only while the method ``needs_warmup``)."""


class NonFiniteError(RuntimeError):
    """A loss or reward became NaN/inf; the message names it and the last good checkpoint."""


def resolve_device(name: str) -> torch.device:
    """``auto`` -> cuda when available, else cpu."""
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    return torch.device(name)


class PPOTrainer:
    """Trains ``policy`` on ``envs`` with PPO (module docstring).

    Args:
        cfg: the PPO settings (:class:`~crl_bench.rl.config.PPOConfig`; its ``asdict`` is the run's
            ``config.json`` and the checkpoint's identity).
        envs: batched envs (:func:`crl_bench.envs.vector.make_vector_env`).
        policy: the actor-critic (None: uniform random actions and no PPO, e.g. ``random``).
        run_dir: where ``metrics.csv``, ``config.json`` and the checkpoint go.
        reward: the reward source (default: the task's reward).
        reward_scaler: the intrinsic reward's running statistics, checkpointed (default: a fresh one).
        pretraining: the method and what comes with it (None: downstream training).
        random_from: the first action the random agent draws (1: never STOP).
        label: the progress bar's label.
    """

    def __init__(self, cfg: PPOConfig, envs, policy: ActorCritic | None, run_dir: Path,
                 reward: RewardSource | None = None, reward_scaler: IntrinsicRewardScaler | None = None,
                 pretraining: Pretraining | None = None, random_from: int = 0, label: str = "",
                 device: torch.device | None = None):
        self.cfg, self.envs, self.policy, self.run_dir = cfg, envs, policy, Path(run_dir)
        self.reward = reward if reward is not None else EnvReward()
        self.pre = pretraining
        self.method = pretraining.method if pretraining is not None else None
        self.random_from, self.label = random_from, label
        self.device = device or resolve_device(cfg.device)
        self.num_envs = envs.num_envs
        self.dist = distributed.context()
        self.frames_per_update = cfg.rollout_steps * self.num_envs * self.dist.world_size
        self.num_updates = math.ceil(cfg.total_frames / self.frames_per_update)
        self.optimizer = (torch.optim.Adam([p for p in policy.parameters() if p.requires_grad], lr=cfg.lr,
                                           eps=cfg.adam_eps) if policy is not None else None)
        self.generator = torch.Generator().manual_seed(distributed.worker_seed(cfg.seed))
        self.state = TrainingState(self.generator, reward_scaler or IntrinsicRewardScaler(self.num_envs, cfg.gamma),
                                   envs, policy, self.optimizer, self.method)
        self.checkpoints = Checkpoints(self.run_dir, asdict(cfg))
        self.overlapping = pretraining is not None and pretraining.overlap and self.dist.world_size == 1
        self.lane = RepresentationLane(threaded=False)  # threaded during train() where allowed
        self._pending = self._bar = self._wandb_run = None
        self._update_start = 0.0
        self._last_arrived: torch.Tensor | None = None
        if policy is not None:
            distributed.broadcast_module(policy)
        for m in (self.method.modules().values() if self.method is not None else ()):
            distributed.broadcast_module(m)
        self.update_idx = 0
        self.frames = 0
        self.metrics_path = self.run_dir / "metrics.csv"

    # ------------------------------------------------------------------ main loop
    def train(self, resume: bool = False, progress: bool = True, stop_after: int | None = None) -> dict:
        """Run to ``cfg.total_frames`` (or ``stop_after`` more updates, to simulate a kill)."""
        self._open_run_dir()
        if resume and self.checkpoints.exists():  # before config.json: a foreign checkpoint leaves the directory
            self.update_idx, self.frames = self.checkpoints.load(self.state)
        if self.dist.is_main:
            keep_rows_through(self.metrics_path, self.update_idx)  # rows of updates not in the checkpoint go
            (self.run_dir / "config.json").write_text(json.dumps(asdict(self.cfg), indent=2))
        storage = self._start_rollouts()
        bar = self._bar = tqdm(total=self.num_updates, initial=self.update_idx, unit="update", desc=self.label,
                               disable=not progress or not self.dist.is_main)
        self.lane, self._pending, done_updates = RepresentationLane(threaded=self.overlapping), None, 0
        if self.pre is not None and self.pre.columns is not None:
            self.pre.columns.prefetch()  # the held-out frames, before the loop
        try:
            while self.update_idx < self.num_updates:
                t0 = self._update_start = time.perf_counter()
                episodes, reward_mean, timing = self.collect(storage)  # logs the previous update's row
                t1 = time.perf_counter()
                step = self._submit_representation_step(storage, reward_mean)
                t2 = time.perf_counter()  # (inline, the representation step ran in between: its own rep_s)
                logs = self.update_policy(storage) if self.policy is not None else {}
                self._check_finite(logs, self.update_idx + 1)
                self.update_idx += 1
                self.frames += self.frames_per_update
                row = {"update": self.update_idx, "frames": self.frames, "reward": reward_mean, "fps": 0.0,
                       "collect_s": t1 - t0, "learn_s": time.perf_counter() - t2,
                       **timing, **{f"episode_{k}": v for k, v in episodes.items()}, **logs}
                done_updates += 1
                self._pending = (row, t0, step)
                storage.after_update()  # (inline, the step has run; threaded, it reads copies)
                checkpoint = self.update_idx % self.cfg.checkpoint_every == 0 or self.update_idx == self.num_updates
                stop = stop_after is not None and done_updates >= stop_after
                if checkpoint or stop or not self.lane.threaded:
                    self._finish_pending()
                if checkpoint:  # between rollouts: the envs' and the rollout's state go in too
                    self.checkpoints.save(self.state, storage, self.update_idx, self.frames)
                if stop:
                    break
            self._finish_pending()
        finally:
            self.lane.close()
            self.lane = RepresentationLane(threaded=False)
        bar.close()
        if self._wandb_run is not None:
            self._wandb_run.finish()
            self._wandb_run = None
        return {"updates": self.update_idx, "frames": self.frames, "finished": self.update_idx >= self.num_updates}

    def _open_run_dir(self) -> None:
        if self.run_dir.exists() and not self.run_dir.is_dir():
            raise ValueError(f"the run directory {self.run_dir} is a file; give --out a directory")
        try:
            self.run_dir.mkdir(parents=True, exist_ok=True)
        except PermissionError:
            raise ValueError(f"cannot create the run directory {self.run_dir} (permission denied); give --out a "
                             "writable directory") from None
        if not os.access(self.run_dir, os.W_OK):
            raise ValueError(f"the run directory {self.run_dir} is not writable; give --out a writable directory")

    def _start_rollouts(self) -> RolloutStorage:
        """Reset the envs (warm-up steps first, where the method needs them) and a storage that
        starts from them, or from the checkpoint's rollout after a resume."""
        obs, _ = self.envs.reset(seed=distributed.worker_seed(self.cfg.seed) + 1000 * self.update_idx)
        if self.method is not None and getattr(self.method, "needs_warmup", False):
            obs = self._warmup(obs)
        storage = RolloutStorage(self.cfg.rollout_steps, self.num_envs, obs_spec_from_batch(obs),
                                 hidden_size=self.policy.hidden_size if self.policy else 1, device=self.device)
        storage.reset(obs, self.policy.initial_state(self.num_envs) if self.policy else None)
        self.checkpoints.restore_rollout(self.envs, storage)
        return storage

    # ------------------------------------------------------------------ rollout
    @torch.no_grad()
    def collect(self, storage: RolloutStorage) -> tuple[dict, float, dict]:
        """Fill ``storage`` with one rollout; return finished-episode means, mean reward, timings
        (and, with the diagnostics, the rollout's action and frame diagnostics)."""
        finished: dict[str, list[float]] = {}
        t_env = t_reward = 0.0
        render0 = self._render_seconds()
        diag = RolloutDiagnostics(ACTION_NAMES) if self.pre is not None and self.pre.columns is not None else None
        finals: list[tuple[int, torch.Tensor, torch.Tensor]] = []  # (step, done mask, final frames)
        self.reward.begin(self.lane)
        for step in range(self.cfg.rollout_steps):
            obs, state, prev_actions, starts = storage.step_inputs()
            if self.policy is not None:
                actions, log_probs, values, new_state = self.policy.act(obs, state, prev_actions, starts)
            else:
                actions, new_state = self._random_actions(), state
                log_probs = values = torch.zeros(self.num_envs)
            t = time.perf_counter()
            next_obs, env_reward, term, trunc, info = self.envs.step(actions.cpu())
            t_env += time.perf_counter() - t
            done = info["done_mask"]
            arrived = None
            if diag is not None or self.reward.needs_arrived:  # an ended episode's last frame, not the next one's first
                arrived = (torch.where(done[:, None, None, None], info["final_obs"]["rgb"], next_obs["rgb"])
                           if bool(done.any()) else next_obs["rgb"])
            if diag is not None:
                diag.step(actions, obs["rgb"], arrived, info, done)
            if (self.reward.keeps_finals or diag is not None) and bool(done.any()):
                finals.append((step, done.clone(), info["final_obs"]["rgb"][done].clone()))
            t = time.perf_counter()
            reward = self.reward.step(arrived, env_reward, done)
            t_reward += time.perf_counter() - t
            bootstrap = None if self.policy is not None else torch.zeros(self.num_envs)
            if self.policy is not None and bool(trunc.any()):
                # value of the final observation, with the state that saw it (bootstrap on truncation)
                bootstrap = self.policy.get_value(_to(info["final_obs"], self.device), new_state,
                                                  actions.to(self.device), torch.zeros_like(done).to(self.device))
            storage.insert(_to(next_obs, self.device), new_state, actions, log_probs, values, reward, done,
                           trunc, bootstrap)
            for k, v in info["episode"].items():
                if bool(done.any()):  # logged as episode_<name>: episode_length, episode_return, ...
                    finished.setdefault(EPISODE_LOG_NAMES.get(k, k), []).extend(v[done].float().tolist())
            self.reward.after_insert(step, storage, finals)
        self._finish_pending()  # the previous update's row (its representation step ran before these rewards)
        self._last_arrived = arrived_frames(storage, finals) if diag is not None else None
        rewards, lane_s, wait_s = self.reward.finish(storage, self.generator)
        means = {k: sum(v) / len(v) for k, v in finished.items() if v}
        render = self._render_seconds() - render0
        out = {"env_s": t_env, "render_s": render, "simulate_s": max(0.0, t_env - render),
               "reward_s": t_reward + lane_s, "reward_wait_s": wait_s}
        if diag is not None:
            out.update(diag.summary())
        return means, sum(rewards) / len(rewards), out

    def _random_actions(self) -> torch.Tensor:
        """Uniform random actions (N,) from ``random_from`` (1: without STOP) to the last action."""
        return torch.randint(self.random_from, self.envs.single_action_space.n, (self.num_envs,),
                             generator=self.generator)

    def _render_seconds(self) -> float:
        fn = getattr(self.envs, "render_seconds", None)
        return float(fn()) if callable(fn) else 0.0

    def _warmup(self, obs: dict) -> dict:
        """Random-agent steps whose frames initialise a method's observation statistics (RND)."""
        frames = [obs["rgb"]]
        for _ in range(self.pre.warmup_steps):
            obs, _, _, _, _ = self.envs.step(self._random_actions())
            frames.append(obs["rgb"])
        self.method.observe_warmup(torch.stack(frames))
        return obs

    # ------------------------------------------------------------------ representation
    def _submit_representation_step(self, storage: RolloutStorage, reward_mean: float):
        """Queue the representation step on this rollout before the PPO update, so that a threaded
        lane runs it beside both the update and the next collection (neither reads the
        representation; the lane's order, and so every number, is the same inline)."""
        frames, self._last_arrived = self._last_arrived, None
        rgb, dones = storage.obs["rgb"], storage.dones
        if self.lane.threaded:  # the lane reads them beside the next collection, which refills storage
            rgb, dones = rgb.clone(), dones.clone()
        return self.lane.submit(self._representation_step, rgb, dones, frames, reward_mean, self.update_idx + 1)

    def _representation_step(self, frames, dones, arrived, reward_mean: float, update: int) -> dict:
        """The diagnostics' reward columns (first, with the representation that made the rollout's
        reward), then the method's representation update; their log columns and ``rep_s``."""
        t = time.perf_counter()
        columns = self.pre.columns if self.pre is not None else None
        logs = columns(arrived, reward_mean, update) if columns is not None else {}
        if self.method is not None:
            logs.update(self.method.update(frames, dones))
        logs["rep_s"] = time.perf_counter() - t
        return logs

    def _finish_pending(self) -> None:
        """Join the pending representation step, check and log its update's row."""
        if self._pending is None:
            return
        row, t0, future = self._pending
        self._pending = None
        t = time.perf_counter()
        logs = future.result()
        logs["rep_wait_s"] = time.perf_counter() - t
        self._check_finite(logs, row["update"])
        row.update(logs)
        # the update's time: to the start of the next one where its representation step ran beside it
        end = self._update_start if self._update_start > t0 else time.perf_counter()
        row["fps"] = self.frames_per_update / (end - t0)
        self._log(row)
        if self._bar is not None:
            self._bar.update(1)
            self._bar.set_postfix({k: f"{row[k]:.3g}" for k in POSTFIX if k in row and row[k] == row[k]})

    # ------------------------------------------------------------------ PPO update
    def update_policy(self, storage: RolloutStorage) -> dict[str, float]:
        """PPO epochs over minibatches of whole env sequences."""
        cfg = self.cfg
        obs, state, prev_actions, starts = storage.step_inputs()
        with torch.no_grad():
            next_value = self.policy.get_value(obs, state, prev_actions, starts)
        advantages, returns = storage.compute_gae(next_value, cfg.gamma, cfg.gae_lambda)
        self.policy.train()
        sums: dict[str, float] = {}
        count = 0
        for _ in range(cfg.ppo_epochs):
            for mb in storage.recurrent_minibatches(advantages, returns, min(cfg.num_minibatches, self.num_envs),
                                                    generator=self.generator):
                log_probs, entropy, values = self.policy.evaluate_actions(
                    mb["obs"], mb["state0"], mb["prev_actions"], mb["episode_starts"], mb["actions"])
                losses = ppo_losses(log_probs, mb["log_probs"], mb["advantages"], values, mb["values"],
                                    mb["returns"], entropy, clip_coef=cfg.clip_coef, value_clip=True,
                                    normalize_advantages=cfg.normalize_advantages)
                loss = (losses["policy_loss"] + cfg.value_coef * losses["value_loss"]
                        - cfg.entropy_coef * losses["entropy"])
                if not torch.isfinite(loss):
                    raise NonFiniteError(f"PPO loss is {float(loss.detach())} at update {self.update_idx + 1}; "
                                         f"{self.checkpoints.last_good()}")
                self.optimizer.zero_grad(set_to_none=True)
                loss.backward()
                distributed.average_gradients(self.policy.parameters())
                nn.utils.clip_grad_norm_(self.policy.parameters(), cfg.max_grad_norm)
                self.optimizer.step()
                for k, v in losses.items():
                    sums[k] = sums.get(k, 0.0) + float(v.detach())
                count += 1
        self.policy.eval()
        return {k: v / count for k, v in sums.items()}

    # ------------------------------------------------------------------ bookkeeping
    def _check_finite(self, logs: dict, update: int) -> None:
        for k, v in logs.items():
            if isinstance(v, float) and not math.isfinite(v):
                raise NonFiniteError(f"{k} is {v} at update {update}; {self.checkpoints.last_good()}")

    def _log(self, row: dict) -> None:
        if not self.dist.is_main:
            return
        if self.cfg.wandb:
            if self._wandb_run is None:  # offline unless WANDB_MODE says otherwise; the same run on resume
                self._wandb_run = tracking.init_run(self.run_dir, asdict(self.cfg))
            self._wandb_run.log(row, step=row["frames"])
        append_row(self.metrics_path, row)


def _to(obs: dict, device: torch.device) -> dict:
    return {k: v.to(device) for k, v in obs.items()}
