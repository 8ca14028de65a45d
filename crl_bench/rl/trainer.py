"""PPO with an LSTM policy over batched envs, shared by pretraining and downstream training.

One update: collect ``rollout_steps`` steps from every env (the reward is the method's intrinsic
reward, normalised by the running std of the discounted intrinsic return, or the task's reward);
compute GAE with bootstrap on truncation; run PPO epochs over minibatches of whole env sequences;
let the method train its representation on the rollout's frames; log; checkpoint atomically
every ``checkpoint_every`` updates (:mod:`crl_bench.rl.checkpointing`). ``resume=True`` continues
from the last checkpoint with the same frame count; the checkpoint also holds the envs' states and
the rollout's carried inputs (:mod:`crl_bench.rl.resume`), so a resumed run continues exactly as
an uninterrupted one. The math (GAE, losses, normalisers) lives in :mod:`crl_bench.rl.ppo_math`.

The work that reads or trains the representation (per-rollout intrinsic rewards, in four parts as
the rollout fills; the diagnostics' reward columns; the representation update) goes through a
:class:`~crl_bench.rl.lane.RepresentationLane`: with ``cfg.overlap_representation`` a second
thread runs it beside the policy update and the next collection, with the same results as inline.

Under ``torchrun`` (:mod:`crl_bench.rl.distributed`) each worker collects from its own envs,
gradients are averaged over workers (DD-PPO), frames count over all workers, and only rank 0
writes files.
"""

from __future__ import annotations

import json
import math
import os
import time
from dataclasses import asdict
from pathlib import Path
from typing import Protocol

import torch
from torch import nn
from tqdm import tqdm

from crl_bench import tracking
from crl_bench.diagnostics import RewardColumns, RolloutDiagnostics
from crl_bench.embodiment import ACTION_NAMES
from crl_bench.envs.vector import BatchedEnv
from crl_bench.models.policy import ActorCritic
from crl_bench.profiles import PretrainConfig
from crl_bench.registry import task_info
from crl_bench.rl import distributed
from crl_bench.rl.checkpointing import CHECKPOINT, TrainerCheckpoints
from crl_bench.rl.lane import RepresentationLane
from crl_bench.rl.ppo_math import IntrinsicRewardScaler, ppo_losses
from crl_bench.rl.run_log import append_row
from crl_bench.rl.storage import RolloutStorage, obs_spec_from_batch

REWARD_PARTS = 4
"""A rollout's per-frame intrinsic rewards are computed in this many parts (see ``_reward_part_steps``)."""
EPISODE_LOG_NAMES = {"episode_len": "length"}
"""``info["episode"]`` keys (ManiSkill's names) logged under another name (``episode_length``)."""


class Method(Protocol):
    """What the trainer asks of a pretraining method (:class:`crl_bench.methods.base.Method` is one):
    a raw intrinsic reward for arriving at frames (``reward_per_frame``: once per rollout, as the
    weights only change after it), a representation update on the rollout's frames, and its
    weights, optimisers and other state for the checkpoint."""

    reward_per_frame: bool
    generator: torch.Generator

    def intrinsic_reward(self, frames: torch.Tensor, dones: torch.Tensor) -> torch.Tensor: ...

    def update(self, frames: torch.Tensor, dones: torch.Tensor) -> dict[str, float]: ...

    def modules(self) -> dict[str, nn.Module]: ...

    def optimizers(self) -> dict[str, torch.optim.Optimizer]: ...

    def extra_state(self) -> dict: ...

    def load_extra_state(self, state: dict) -> None: ...


class NonFiniteError(RuntimeError):
    """A loss or reward became NaN/inf; the message names it and the last good checkpoint."""


def resolve_device(name: str) -> torch.device:
    """``auto`` -> cuda when available, else cpu."""
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    return torch.device(name)


class PPOTrainer(TrainerCheckpoints):
    """Trains ``policy`` on ``envs`` with PPO; ``method`` supplies intrinsic rewards (or None).

    Args:
        cfg: the run's settings (PPO fields of :class:`PretrainConfig`).
        envs: batched envs (:func:`crl_bench.envs.vector.make_vector_env`).
        policy: the actor-critic (None: uniform random actions and no PPO, e.g. ``random``).
        method: the pretraining method (None for purely extrinsic downstream training).
        run_dir: where ``metrics.csv``, ``config.json`` and the checkpoint go.
        intrinsic: reward from ``method.intrinsic_reward`` (True) or the envs' reward (False).
    """

    def __init__(self, cfg: PretrainConfig, envs: BatchedEnv, policy: ActorCritic | None, method: Method | None,
                 run_dir: Path, intrinsic: bool = True, device: torch.device | None = None):
        self.cfg, self.envs, self.policy, self.method = cfg, envs, policy, method
        self.run_dir = Path(run_dir)
        self.intrinsic = intrinsic
        self.device = device or resolve_device(cfg.device)
        self.num_envs = envs.num_envs
        self.dist = distributed.context()
        self.frames_per_update = cfg.rollout_steps * self.num_envs * self.dist.world_size
        self.num_updates = math.ceil(cfg.total_frames / self.frames_per_update)
        self.optimizer = (torch.optim.Adam([p for p in policy.parameters() if p.requires_grad], lr=cfg.lr,
                                           eps=cfg.adam_eps) if policy is not None else None)
        self.reward_norm = IntrinsicRewardScaler(self.num_envs, gamma=cfg.gamma,
                                                 stat=getattr(cfg, "reward_norm_stat", "return_std"))
        self.diagnostics = bool(getattr(cfg, "diagnostics", False)) and intrinsic and method is not None
        self.reward_columns = RewardColumns(cfg, method, self.run_dir) if self.diagnostics else None
        self.lane = RepresentationLane(threaded=False)  # threaded during train() where allowed
        self._pending = self._bar = None
        self._update_start = 0.0
        self._last_arrived: torch.Tensor | None = None
        self.generator = torch.Generator().manual_seed(distributed.worker_seed(cfg.seed))
        if policy is not None:
            distributed.broadcast_module(policy)
        if method is not None:
            for m in method.modules().values():
                distributed.broadcast_module(m)
        self.update_idx = 0
        self.frames = 0
        self.metrics_path = self.run_dir / "metrics.csv"

    # ------------------------------------------------------------------ main loop
    def train(self, resume: bool = False, progress: bool = True, stop_after: int | None = None) -> dict:
        """Run to ``cfg.total_frames`` (or ``stop_after`` more updates, to simulate a kill)."""
        if self.run_dir.exists() and not self.run_dir.is_dir():
            raise ValueError(f"the run directory {self.run_dir} is a file; give --out a directory")
        try:
            self.run_dir.mkdir(parents=True, exist_ok=True)
        except PermissionError:
            raise ValueError(f"cannot create the run directory {self.run_dir} (permission denied); give --out a "
                             "writable directory") from None
        if not os.access(self.run_dir, os.W_OK):
            raise ValueError(f"the run directory {self.run_dir} is not writable; give --out a writable directory")
        if resume and (self.run_dir / CHECKPOINT).exists():
            self.load_checkpoint()  # before config.json is written: a foreign checkpoint leaves the directory as it was
        elif self.dist.is_main:
            self._truncate_metrics()  # starting at update 0: rows of an earlier start of this run go
        if self.dist.is_main:
            (self.run_dir / "config.json").write_text(json.dumps(asdict(self.cfg), indent=2))
        obs, _ = self.envs.reset(seed=distributed.worker_seed(self.cfg.seed) + 1000 * self.update_idx)
        if self.method is not None and getattr(self.method, "needs_warmup", False):
            obs = self._warmup(obs)
        storage = RolloutStorage(self.cfg.rollout_steps, self.num_envs, obs_spec_from_batch(obs),
                                 hidden_size=self.policy.hidden_size if self.policy else 1, device=self.device)
        storage.reset(obs, self.policy.initial_state(self.num_envs) if self.policy else None)
        self._restore_rollout(storage)
        bar = tqdm(total=self.num_updates, initial=self.update_idx, disable=not progress or not self.dist.is_main,
                   unit="update",
                   desc=f"{self.cfg.method} {self.envs.task}")
        done_updates = 0
        self.lane, self._pending, self._bar = RepresentationLane(threaded=self._can_overlap()), None, bar
        if self.reward_columns is not None:
            self.reward_columns.prefetch()  # the held-out frames, before the loop
        try:
            while self.update_idx < self.num_updates:
                t0 = self._update_start = time.perf_counter()
                episodes, reward_mean, timing = self.collect(storage)  # logs the previous update's row
                t1 = time.perf_counter()
                # the representation step on this rollout, queued before the PPO update so that a
                # threaded lane runs it beside both the update and the next collection (neither reads
                # the representation; the lane's order, and so every number, is the same inline)
                frames, self._last_arrived = self._last_arrived, None
                rgb, dones = storage.obs["rgb"], storage.dones
                if self.lane.threaded:  # the lane reads them beside the next collection, which refills storage
                    rgb, dones = rgb.clone(), dones.clone()
                step = self.lane.submit(self._representation_step, rgb, dones, frames, reward_mean,
                                        self.update_idx + 1)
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
                if checkpoint:
                    self.save_checkpoint()  # between rollouts: the envs' and the rollout's state go in too
                if stop:
                    break
            self._finish_pending()
        finally:
            self.lane.close()
            self.lane = RepresentationLane(threaded=False)
        bar.close()
        if getattr(self, "_wandb_run", None) is not None:
            self._wandb_run.finish()
            self._wandb_run = None
        return {"updates": self.update_idx, "frames": self.frames, "finished": self.update_idx >= self.num_updates}

    def _can_overlap(self) -> bool:
        """Whether the representation step may run beside the next policy update and collection
        (``cfg.overlap_representation``): only where neither reads the representation model, i.e.
        the method's reward is computed once per rollout after it (crl, atc) or there is no policy
        (random), and not under torchrun (two threads' collectives could interleave)."""
        m = self.method
        return (bool(getattr(self.cfg, "overlap_representation", False)) and m is not None
                and self.dist.world_size == 1 and (m.reward_per_frame or self.policy is None))

    def _representation_step(self, frames, dones, arrived, reward_mean: float, update: int) -> dict:
        """The method's representation update on a rollout's frames and the diagnostics' reward
        columns (computed first, with the representation that made the rollout's reward); returns
        their log columns with their own timing (``rep_s``)."""
        t = time.perf_counter()
        logs = self.reward_columns(arrived, reward_mean, update) if self.reward_columns is not None else {}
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
            self._bar.set_postfix({k: f"{row[k]:.3g}" for k in ("fps", "reward", "contrastive_loss",
                                                             "episode_endpoint_tiles", "episode_softspl")
                             if k in row and row[k] == row[k]})

    # ------------------------------------------------------------------ rollout
    @torch.no_grad()
    def collect(self, storage: RolloutStorage) -> tuple[dict, float, dict]:
        """Fill ``storage`` with one rollout; return finished-episode means, mean reward, timings
        (and, with ``cfg.diagnostics``, the rollout's action and frame diagnostics)."""
        finished: dict[str, list[float]] = {}
        rewards = []
        t_env = t_reward = 0.0
        render0 = self._render_seconds()
        intrinsic = self.intrinsic and self.method is not None and self.policy is not None
        per_rollout = intrinsic and self.method.reward_per_frame
        raw_steps: list[torch.Tensor] = []  # per-step raw intrinsic rewards, scaled after the rollout
        finals: list[tuple[int, torch.Tensor, torch.Tensor]] = []  # (step, done mask, final frames)
        diag = RolloutDiagnostics(ACTION_NAMES) if self.diagnostics else None
        part_steps = self._reward_part_steps() if per_rollout else 0
        part_start, parts = 0, []  # per-rollout rewards, computed in parts
        for step in range(self.cfg.rollout_steps):
            obs, state, prev_actions, starts = storage.step_inputs()
            if self.policy is not None:
                actions, log_probs, values, new_state = self.policy.act(obs, state, prev_actions, starts)
            else:
                actions = self._random_actions()
                log_probs = values = torch.zeros(self.num_envs)
                new_state = state
            t = time.perf_counter()
            next_obs, env_reward, term, trunc, info = self.envs.step(actions.cpu())
            t_env += time.perf_counter() - t
            done = info["done_mask"]
            if diag is not None or (intrinsic and not per_rollout):
                arrived = (torch.where(done[:, None, None, None], info["final_obs"]["rgb"], next_obs["rgb"])
                           if bool(done.any()) else next_obs["rgb"])
            if diag is not None:
                diag.step(actions, obs["rgb"], arrived, info, done)
            if (per_rollout or diag is not None) and bool(done.any()):
                finals.append((step, done.clone(), info["final_obs"]["rgb"][done].clone()))
            t = time.perf_counter()
            if per_rollout:  # computed after the rollout (see _rollout_raw_rewards)
                reward = torch.zeros(self.num_envs)
            elif intrinsic:  # per step (e.g. counts count visits as they happen); scaled after the rollout
                raw_steps.append(self.method.intrinsic_reward(arrived, done).float().cpu())
                reward = torch.zeros(self.num_envs)
            else:
                reward = env_reward
                rewards.append(float(env_reward.mean()))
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
            if per_rollout and (step + 1 - part_start == part_steps or step + 1 == self.cfg.rollout_steps):
                # the representation lane rewards these steps' frames once the previous update trained it
                part = (self._arrived_frames(storage, finals, part_start, step + 1),
                        storage.dones[part_start: step + 1].clone())
                parts.append(self.lane.submit(self._raw_rewards, *part))
                part_start = step + 1
        self._finish_pending()  # the previous update's row (its representation step ran before these rewards)
        self._last_arrived = self._arrived_frames(storage, finals) if diag is not None else None
        t_wait = 0.0
        if intrinsic:
            if per_rollout:
                t = time.perf_counter()
                done_parts = [p.result() for p in parts]
                t_wait = time.perf_counter() - t
                raw = torch.cat([r for r, _ in done_parts])
                t_reward += sum(seconds for _, seconds in done_parts)  # computing them, wherever it ran
            else:
                raw = torch.stack(raw_steps)
            self._write_rewards(storage, raw)
            rewards = raw.mean(dim=1).tolist()
        means = {k: sum(v) / len(v) for k, v in finished.items() if v}
        render = self._render_seconds() - render0
        out = {"env_s": t_env, "render_s": render, "simulate_s": max(0.0, t_env - render), "reward_s": t_reward,
               "reward_wait_s": t_wait}
        if diag is not None:
            out.update(diag.summary())
        return means, sum(rewards) / len(rewards), out

    def _arrived_frames(self, storage: RolloutStorage, finals: list, start: int = 0,
                        stop: int | None = None) -> torch.Tensor:
        """(stop - start, N, H, W, 3), a copy: the frame each step of ``[start, stop)`` arrived at
        (an episode's final frame where it ended)."""
        stop = self.cfg.rollout_steps if stop is None else stop
        frames = storage.arrived_obs["rgb"][start:stop].clone()
        for step, done, final in finals:
            if start <= step < stop:
                frames[step - start][done.to(frames.device)] = final.to(frames.device)
        return frames

    def _reward_part_steps(self) -> int:
        """Steps per part of a rollout whose intrinsic rewards are computed together: a quarter of
        the rollout (so the lane can start on the first parts while the rest is collected), and at
        most ``4 * rep_batch_size`` frames (memory)."""
        most = max(1, max(self.num_envs, 4 * self.cfg.rep_batch_size) // self.num_envs)
        return max(1, min(math.ceil(self.cfg.rollout_steps / REWARD_PARTS), most))

    @torch.no_grad()
    def _raw_rewards(self, frames: torch.Tensor, dones: torch.Tensor) -> tuple[torch.Tensor, float]:
        """The raw intrinsic rewards (S, N) of S steps' arrived frames (S, N, H, W, 3), and the
        seconds they took (run on the representation lane)."""
        t = time.perf_counter()
        steps, n = frames.shape[:2]
        raw = self.method.intrinsic_reward(frames.reshape(steps * n, *frames.shape[2:]), dones.reshape(-1))
        return raw.float().cpu().reshape(steps, n), time.perf_counter() - t

    def _write_rewards(self, storage: RolloutStorage, raw: torch.Tensor) -> None:
        """Scale raw intrinsic rewards (T, N) (``cfg.reward_norm``) into ``storage.rewards``; with
        ``cfg.reward_shuffle`` (an ablation control) permute them over the rollout first."""
        r = self.reward_norm(raw, storage.dones.cpu()) if self.cfg.reward_norm else raw
        if getattr(self.cfg, "reward_shuffle", False):
            r = r.reshape(-1)[torch.randperm(r.numel(), generator=self.generator)].reshape(r.shape)
        storage.rewards[:] = r.to(storage.rewards.device, storage.rewards.dtype).reshape(storage.rewards.shape)

    def _random_actions(self) -> torch.Tensor:
        """Uniform random actions (N,); without STOP where STOP would end an exploration episode
        (``cfg.stop_ends_episode``), so a random walker's episodes keep their full length and its
        coverage per episode compares with a learnt policy's at equal length, unless the method's
        random agent stops (``random-stop``: the CRL authors' protocol, all six actions)."""
        explore = not task_info(self.envs.task).has_goal
        stops = bool(getattr(self.method, "random_stops", False))
        low = 1 if explore and getattr(self.cfg, "stop_ends_episode", False) and not stops else 0
        return torch.randint(low, self.envs.single_action_space.n, (self.num_envs,), generator=self.generator)

    def _render_seconds(self) -> float:
        fn = getattr(self.envs, "render_seconds", None)
        return float(fn()) if callable(fn) else 0.0

    def _warmup(self, obs: dict) -> dict:
        """Random-agent steps whose frames initialise a method's observation statistics (RND)."""
        frames = [obs["rgb"]]
        for _ in range(self.cfg.rnd_init_steps):
            actions = self._random_actions()
            obs, _, _, _, _ = self.envs.step(actions)
            frames.append(obs["rgb"])
        self.method.observe_warmup(torch.stack(frames))
        return obs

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
                                         f"{self._last_good()}")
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
                raise NonFiniteError(f"{k} is {v} at update {update}; {self._last_good()}")

    def _log(self, row: dict) -> None:
        if not self.dist.is_main:
            return
        if self.cfg.wandb:
            self._wandb().log(row, step=row["frames"])
        append_row(self.metrics_path, row)

    def _wandb(self):
        """The wandb run of the run directory (:mod:`crl_bench.tracking`: offline unless WANDB_MODE
        says otherwise, the same run again on resume)."""
        if getattr(self, "_wandb_run", None) is None:
            self._wandb_run = tracking.init_run(self.run_dir, asdict(self.cfg))
        return self._wandb_run



def _to(obs: dict, device: torch.device) -> dict:
    return {k: v.to(device) for k, v in obs.items()}
