"""The trainer's checkpoints: what a run saves, and how it resumes.

A checkpoint (``checkpoint/state.safetensors`` in the run directory, written atomically every
``checkpoint_every`` updates) holds the models, optimisers, reward statistics, every RNG and the next
rollout's start (:mod:`crl_bench.rl.resume`). :class:`Checkpoints` writes and reads it for the
parts a :class:`TrainingState` names; loading checks that the checkpoint is this run's (method and
:data:`RESUME_MUST_MATCH`) and names the file and the fix when it is damaged or foreign.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch

from crl_bench.checkpoint import CheckpointError, load_state, save_state
from crl_bench.files import remove_stale_temp_files
from crl_bench.rl import distributed
from crl_bench.rl.resume import restore_rollout, rollout_state
from crl_bench.rl.storage import RolloutStorage

CHECKPOINT = "checkpoint/state.safetensors"
"""The checkpoint's path inside a run directory."""

RESUME_MUST_MATCH = ("task", "image_size", "num_envs", "rollout_steps", "hidden_size", "encoder", "policy_encoder",
                     "projection_hidden", "rep_batch_size")
"""Config fields a resumed run must share with its checkpoint (another profile's run differs in them)."""


@dataclass
class TrainingState:
    """The parts of a run a checkpoint holds (None: the run has no such part)."""

    generator: torch.Generator
    """The trainer's generator (random actions, minibatches, reward shuffles)."""
    reward_scaler: Any
    """The intrinsic reward's running statistics (``state_dict``/``load_state_dict``)."""
    envs: Any = None
    """The batched envs (their resume state: :mod:`crl_bench.rl.resume`)."""
    policy: torch.nn.Module | None = None
    optimizer: torch.optim.Optimizer | None = None
    """The policy's optimiser."""
    method: Any = None
    """The pretraining method (its modules, optimisers, extra state and generator)."""


class Checkpoints:
    """The checkpoint of the run in ``run_dir`` whose settings are ``config`` (a config's ``asdict``)."""

    def __init__(self, run_dir: Path, config: dict):
        self.run_dir, self.config = Path(run_dir), config
        self.path = self.run_dir / CHECKPOINT
        self._resume: tuple[dict | None, torch.Tensor | None] = (None, None)

    def exists(self) -> bool:
        return self.path.exists()

    def last_good(self) -> str:
        """What an error message says about the checkpoint a failure leaves."""
        return (f"the last good checkpoint ({self.path}) is kept; resume with --resume" if self.path.exists()
                else "no checkpoint was written yet")

    def save(self, parts: TrainingState, storage: RolloutStorage | None, update: int, frames: int) -> Path:
        """Atomically write everything needed to resume (rank 0 only; the others wait for it).
        A failed write (CheckpointWriteError) keeps the last good checkpoint."""
        if distributed.context().is_main:
            save_state(self.path, _state(parts, storage), {"update": update, "frames": frames, "config": self.config})
        distributed.barrier()
        return self.path

    def load(self, parts: TrainingState) -> tuple[int, int]:
        """Restore ``parts`` from the checkpoint; ``(update, frames)`` it was taken at. The rollout's
        start goes back with :meth:`restore_rollout` once the storage exists."""
        remove_stale_temp_files(self.path)  # a write the kill interrupted
        try:
            state, meta = load_state(self.path)
        except CheckpointError as e:
            raise CheckpointError(f"{e}; --resume cannot continue from it: move the run directory {self.run_dir} "
                                  "away to start the run over, or use a new --out") from None
        self._check_settings(meta.get("config", {}))
        try:
            if parts.policy is not None:
                parts.policy.load_state_dict(state["policy"])
                parts.optimizer.load_state_dict(state["policy_opt"])
            if parts.method is not None:
                for k, m in parts.method.modules().items():
                    m.load_state_dict(state["method"][k])
                for k, o in parts.method.optimizers().items():
                    o.load_state_dict(state["method_opt"][k])
                parts.method.load_extra_state(state.get("method_extra", {}))
                if "method_generator" in state:
                    parts.method.generator.set_state(state["method_generator"])
        except (KeyError, RuntimeError, ValueError) as e:
            raise CheckpointError(f"{self.path} does not match this run's models: {e}") from e
        parts.reward_scaler.load_state_dict(state["reward_norm"])
        parts.generator.set_state(state["generator"])
        torch.set_rng_state(state["torch_rng"])
        self._resume = (state.get("rollout"), state["torch_rng"])
        return int(meta["update"]), int(meta["frames"])

    def _check_settings(self, saved: dict) -> None:
        if saved.get("method") != self.config.get("method"):
            raise CheckpointError(f"{self.path} belongs to method {saved.get('method')!r}, not "
                                  f"{self.config.get('method')!r}")
        differ = [k for k in RESUME_MUST_MATCH if k in saved and saved[k] != self.config.get(k, saved[k])]
        if differ:
            was = ", ".join(f"{k}={saved[k]!r}" for k in differ)
            now = ", ".join(f"{k}={self.config.get(k)!r}" for k in differ)
            raise CheckpointError(f"{self.path} was made with other settings ({was}; this run: {now}): another "
                                  "profile's run; resume it with its own profile or use a new --out")

    def restore_rollout(self, envs, storage: RolloutStorage) -> None:
        """After :meth:`load`, put the checkpoint's env states and rollout inputs back
        (:mod:`crl_bench.rl.resume`) and its torch RNG state again (the env resets since the load
        may have drawn from it)."""
        saved, rng = self._resume
        self._resume = (None, None)
        if saved is not None:
            try:
                restore_rollout(envs, storage, saved)
            except (KeyError, ValueError) as e:
                raise CheckpointError(f"{self.path}: its env state does not fit this run's envs ({e}); use a new "
                                      "--out") from e
        if rng is not None:
            torch.set_rng_state(rng)


def _state(parts: TrainingState, storage: RolloutStorage | None) -> dict:
    state = {"reward_norm": parts.reward_scaler.state_dict(), "generator": parts.generator.get_state(),
             "torch_rng": torch.get_rng_state()}
    rollout = rollout_state(parts.envs, storage)
    if rollout is not None:
        state["rollout"] = rollout
    if isinstance(getattr(parts.method, "generator", None), torch.Generator):
        state["method_generator"] = parts.method.generator.get_state()
    if parts.policy is not None:
        state["policy"] = parts.policy.state_dict()
        state["policy_opt"] = parts.optimizer.state_dict()
    if parts.method is not None:
        state["method"] = {k: m.state_dict() for k, m in parts.method.modules().items()}
        state["method_opt"] = {k: o.state_dict() for k, o in parts.method.optimizers().items()}
        state["method_extra"] = parts.method.extra_state()
    return state
