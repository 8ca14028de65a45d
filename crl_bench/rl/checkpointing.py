"""The trainer's checkpoints: what :class:`~crl_bench.rl.trainer.PPOTrainer` saves, and how a run resumes.

A checkpoint (``checkpoint/state.safetensors`` in the run directory, written atomically every
``checkpoint_every`` updates) holds the models, optimisers, reward statistics, every RNG and the next
rollout's start (:mod:`crl_bench.rl.resume`). Loading it checks that it is this run's (method and
:data:`RESUME_MUST_MATCH`) and names the file and the fix when it is damaged or foreign.
"""

from __future__ import annotations

from dataclasses import asdict
from pathlib import Path

import torch

from crl_bench.checkpoint import CheckpointError, load_state, save_state
from crl_bench.files import remove_stale_temp_files
from crl_bench.rl import distributed
from crl_bench.rl.resume import restore_rollout, rollout_state
from crl_bench.rl.run_log import keep_rows_through
from crl_bench.rl.storage import RolloutStorage

CHECKPOINT = "checkpoint/state.safetensors"
"""The checkpoint's path inside a run directory."""

RESUME_MUST_MATCH = ("task", "image_size", "num_envs", "rollout_steps", "hidden_size", "encoder", "policy_encoder",
                     "projection_hidden", "rep_batch_size")
"""Config fields a resumed run must share with its checkpoint (another profile's run differs in them)."""


class TrainerCheckpoints:
    """Checkpoint saving and loading of :class:`~crl_bench.rl.trainer.PPOTrainer` (a mixin: it uses the
    trainer's ``cfg``, ``run_dir``, ``policy``, ``optimizer``, ``method``, ``envs``, ``reward_norm``,
    ``generator``, ``dist``, ``update_idx``, ``frames`` and ``metrics_path``)."""

    def _last_good(self) -> str:
        path = self.run_dir / CHECKPOINT
        return (f"the last good checkpoint ({path}) is kept; resume with --resume" if path.exists()
                else "no checkpoint was written yet")

    def _state(self) -> dict:
        state = {"reward_norm": self.reward_norm.state_dict(), "generator": self.generator.get_state(),
                 "torch_rng": torch.get_rng_state()}
        rollout = rollout_state(self.envs, getattr(self, "_storage", None))
        if rollout is not None:
            state["rollout"] = rollout
        if isinstance(getattr(self.method, "generator", None), torch.Generator):
            state["method_generator"] = self.method.generator.get_state()
        if self.policy is not None:
            state["policy"] = self.policy.state_dict()
            state["policy_opt"] = self.optimizer.state_dict()
        if self.method is not None:
            state["method"] = {k: m.state_dict() for k, m in self.method.modules().items()}
            state["method_opt"] = {k: o.state_dict() for k, o in self.method.optimizers().items()}
            state["method_extra"] = self.method.extra_state()
        return state

    def save_checkpoint(self) -> Path:
        """Atomically write everything needed to resume (rank 0 only; the others wait for it)."""
        path = self.run_dir / CHECKPOINT
        if not self.dist.is_main:
            distributed.barrier()
            return path
        save_state(path, self._state(), {"update": self.update_idx, "frames": self.frames,
                                         "config": asdict(self.cfg)})  # CheckpointWriteError keeps the last good one
        distributed.barrier()
        return path

    def load_checkpoint(self) -> None:
        """Restore from the run's checkpoint (names the problem if it is corrupt or foreign)."""
        path = self.run_dir / CHECKPOINT
        remove_stale_temp_files(path)  # a write the kill interrupted
        try:
            state, meta = load_state(path)
        except CheckpointError as e:
            raise CheckpointError(f"{e}; --resume cannot continue from it: move the run directory {self.run_dir} "
                                  "away to start the run over, or use a new --out") from None
        saved = meta.get("config", {})
        if saved.get("method") != self.cfg.method:
            raise CheckpointError(f"{path} belongs to method {saved.get('method')!r}, not {self.cfg.method!r}")
        differ = [k for k in RESUME_MUST_MATCH if k in saved and saved[k] != getattr(self.cfg, k, saved[k])]
        if differ:
            was = ", ".join(f"{k}={saved[k]!r}" for k in differ)
            now = ", ".join(f"{k}={getattr(self.cfg, k)!r}" for k in differ)
            raise CheckpointError(f"{path} was made with other settings ({was}; this run: {now}): another profile's "
                                  "run; resume it with its own profile or use a new --out")
        try:
            if self.policy is not None:
                self.policy.load_state_dict(state["policy"])
                self.optimizer.load_state_dict(state["policy_opt"])
            if self.method is not None:
                for k, m in self.method.modules().items():
                    m.load_state_dict(state["method"][k])
                for k, o in self.method.optimizers().items():
                    o.load_state_dict(state["method_opt"][k])
                self.method.load_extra_state(state.get("method_extra", {}))
                if "method_generator" in state:
                    self.method.generator.set_state(state["method_generator"])
        except (KeyError, RuntimeError, ValueError) as e:
            raise CheckpointError(f"{path} does not match this run's models: {e}") from e
        self.reward_norm.load_state_dict(state["reward_norm"])
        self.generator.set_state(state["generator"])
        torch.set_rng_state(state["torch_rng"])
        self.update_idx, self.frames = int(meta["update"]), int(meta["frames"])
        self._resume = (state.get("rollout"), state["torch_rng"])
        if self.dist.is_main:
            self._truncate_metrics()

    def _restore_rollout(self, storage: RolloutStorage) -> None:
        """Keep ``storage`` for checkpoints; after :meth:`load_checkpoint`, put the checkpoint's env
        states and rollout inputs back (:mod:`crl_bench.rl.resume`) and its torch RNG state again."""
        self._storage = storage
        saved, rng = getattr(self, "_resume", (None, None))
        self._resume = (None, None)
        if saved is not None:
            try:
                restore_rollout(self.envs, storage, saved)
            except (KeyError, ValueError) as e:
                raise CheckpointError(f"{self.run_dir / CHECKPOINT}: its env state does not fit this run's envs "
                                      f"({e}); use a new --out") from e
        if rng is not None:
            torch.set_rng_state(rng)  # the env resets since the load may have drawn from it

    def _truncate_metrics(self) -> None:
        """Keep the metric rows of updates up to the current one, once each (:mod:`crl_bench.rl.run_log`)."""
        keep_rows_through(self.metrics_path, self.update_idx)
