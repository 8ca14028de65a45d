"""Batching the per-env results of a vector env into tensors: observations, the numeric infos, and
the final observations and infos of the episodes a step finished, as gymnasium
(:func:`gymnasium_finals`) and ManiSkill (:func:`maniskill_finals`) report them
(:class:`crl_bench.envs.vector.BatchedEnv`'s ``info`` contract)."""

from __future__ import annotations

from typing import Any

import numpy as np
import torch

__all__ = ["gymnasium_finals", "maniskill_finals"]

_NOT_INFO = ("final_obs", "final_info", "final_observation", "episode", "reconfigure")
"""Vector-info entries that are not per-env numbers of the current step."""


def _obs_to_torch(obs: dict) -> dict[str, torch.Tensor]:
    return {k: torch.as_tensor(v) for k, v in obs.items()}


def _clone(obs: dict) -> dict[str, torch.Tensor]:
    return {k: v.clone() for k, v in obs.items()}


def _batched_info(info: dict, n: int, device) -> dict[str, torch.Tensor]:
    """The (N, ...) numeric entries of a vector info (masks, finals and ``reconfigure`` dropped)."""
    out = {}
    for k, v in info.items():
        if k.startswith("_") or k in _NOT_INFO:
            continue
        if isinstance(v, np.ndarray) and v.dtype == object:
            continue
        if isinstance(v, (np.ndarray, torch.Tensor)) and v.ndim >= 1 and v.shape[0] == n:
            out[k] = torch.as_tensor(v, device=device)
    return out


def gymnasium_finals(info: dict, obs: dict[str, torch.Tensor], done: torch.Tensor):
    """Final observations and infos from a gymnasium ``SAME_STEP`` vector info.

    gymnasium puts ``info["final_obs"]`` as an object array of per-env observation dicts (None where
    not done) and ``info["final_info"]`` as a dict of (N,) arrays with ``_key`` masks. Returns
    ``(final_obs, final_info)``: dicts of (N, ...) tensors, ``final_obs`` equal to ``obs`` where not done.
    """
    final_obs = _clone(obs)
    per_env = info.get("final_obs")
    for i in torch.nonzero(done).flatten().tolist():
        for k in final_obs:
            final_obs[k][i] = torch.as_tensor(per_env[i][k], device=final_obs[k].device)
    return final_obs, _batched_info(info.get("final_info", {}), done.shape[0], done.device)


def maniskill_finals(info: dict, obs: dict[str, torch.Tensor], done: torch.Tensor):
    """Final observations and infos from a ``ManiSkillVectorEnv`` info (same return as :func:`gymnasium_finals`).

    ManiSkill puts the whole pre-reset batch in ``info["final_observation"]`` / ``info["final_info"]``
    (only when some env is done), with ``_final_info`` masks.
    """
    if "final_observation" not in info:
        return _clone(obs), {}
    return dict(info["final_observation"]), _batched_info(info["final_info"], done.shape[0], done.device)


def _batch_results(results) -> Any:
    results = list(results)
    if all(isinstance(r, (torch.Tensor, np.ndarray)) for r in results):
        ts = [torch.as_tensor(r) for r in results]
        if all(t.ndim >= 1 for t in ts):
            return torch.cat(ts, dim=0)
        return torch.stack(ts)
    if all(isinstance(r, (bool, int, float, np.number)) for r in results):
        return torch.as_tensor(results)
    return results
