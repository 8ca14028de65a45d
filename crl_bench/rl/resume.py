"""Resuming a run exactly where it stopped: the part of a checkpoint beyond weights and RNGs.

A trainer checkpoint (:class:`crl_bench.rl.checkpointing.Checkpoints`) holds the models,
optimisers, RNGs and reward statistics. :func:`rollout_state` adds what the *next* rollout starts
from: every env's state, episode and episode schedule
(:meth:`crl_bench.envs.vector.BatchedEnv.get_resume_state`) and the rollout's carried inputs (the
last observation, the recurrent state, the previous actions, the episode-start flags).
:func:`restore_rollout` puts them back, so a resumed run steps the same envs from the same states
with the same RNGs and, on the CPU backend, writes the weights, metrics and tables of a run that was
never stopped, byte for byte (``tests/reliability``).

Left out, and so resumed from a reseeded reset (statistically the same run, not the same bytes): a
checkpoint written by code before this module, a run under ``torchrun`` (rank 0 writes the
checkpoint and holds only its own envs) and a checkpoint taken right after the env workers were
replaced.
"""

from __future__ import annotations

import torch

from crl_bench.rl import distributed
from crl_bench.rl.storage import RolloutStorage

__all__ = ["restore_rollout", "rollout_state"]


def rollout_state(envs, storage: RolloutStorage | None) -> dict | None:
    """The envs' resume state and the rollout's carried inputs, taken between two rollouts; None
    where it cannot be taken (see the module doc)."""
    if storage is None or storage.step != 0 or distributed.context().world_size > 1:
        return None
    get = getattr(envs, "get_resume_state", None)
    envs_state = get() if callable(get) else None
    if envs_state is None:
        return None
    obs, state, prev_actions, starts = storage.step_inputs()
    return {"envs": envs_state, "obs": {k: v.detach().cpu().clone() for k, v in obs.items()},
            "recurrent": tuple(s.detach().cpu().clone() for s in state),
            "prev_actions": prev_actions.detach().cpu().clone(), "episode_starts": starts.detach().cpu().clone()}


def restore_rollout(envs, storage: RolloutStorage, saved: dict) -> None:
    """Put :func:`rollout_state`'s ``saved`` back into ``envs`` and ``storage`` (a freshly reset
    storage of the same shape). ValueError naming what does not fit."""
    envs.set_resume_state(saved["envs"])
    obs = saved["obs"]
    if set(obs) != set(storage.obs_spec):
        raise ValueError(f"the saved rollout has observations {sorted(obs)}, this run {sorted(storage.obs_spec)}")
    storage.reset({k: torch.as_tensor(v) for k, v in obs.items()}, tuple(saved["recurrent"]),
                  torch.as_tensor(saved["prev_actions"]), torch.as_tensor(saved["episode_starts"]))
