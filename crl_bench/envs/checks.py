"""Argument checks of the navigation envs: each bad input a ValueError naming the problem and the
fix, raised before any expensive work (an unsupported ``obs_mode`` used to take ~27 s to fail)."""

from __future__ import annotations

import numpy as np
import torch

from crl_bench.embodiment import ACTION_NAMES


class UnsupportedObsMode(ValueError, NotImplementedError):
    """An ``obs_mode`` the tasks do not observe: a ValueError, and a NotImplementedError as ManiSkill
    raises for an obs mode it lacks."""


def check_env_args(image_size, robot_uids, obs_modes: tuple[str, ...], kwargs: dict) -> None:
    """The constructor arguments of a :class:`~crl_bench.envs.nav_base.NavEnv` ManiSkill would
    otherwise reject late or not at all."""
    if not isinstance(image_size, int) or not 16 <= image_size <= 1024:
        raise ValueError(f"image_size must be an int in [16, 1024], got {image_size!r}")
    if kwargs.get("obs_mode") not in (None, *obs_modes):
        raise UnsupportedObsMode(f"obs_mode {kwargs['obs_mode']!r} is not supported; crl-bench tasks observe "
                                 f"{', '.join(obs_modes)} (plus the task's goal)")
    if robot_uids not in ("none", None):
        raise ValueError(f"crl-bench tasks have no robot; robot_uids must be 'none', got {robot_uids!r}")
    if kwargs.get("num_envs", 1) > 1 and kwargs.get("sim_backend", "auto") in ("cpu", "physx_cpu"):
        raise ValueError(f"num_envs={kwargs['num_envs']} needs the GPU backend (sim_backend='physx_cuda'); on "
                         "physx_cpu run one env per process and vectorise with crl_bench.envs.make_vector_env")


def check_actions(action, num_envs: int, device) -> torch.Tensor:
    """One integer action per env as a (N,) long tensor on ``device``; a named error otherwise."""
    a = torch.as_tensor(np.asarray(action) if not torch.is_tensor(action) else action, device=device)
    names = f"0-{len(ACTION_NAMES) - 1}: {', '.join(ACTION_NAMES)}"
    if a.dtype.is_floating_point or a.dtype.is_complex or a.dtype == torch.bool:
        raise ValueError(f"actions must be integers ({names}), got dtype {a.dtype}")
    a = a.reshape(-1).long()
    if a.numel() != num_envs:
        raise ValueError(f"expected {num_envs} action(s), got shape {tuple(a.shape)}")
    if torch.any((a < 0) | (a >= len(ACTION_NAMES))):
        raise ValueError(f"actions must be integers in [0, {len(ACTION_NAMES) - 1}] "
                         f"({', '.join(ACTION_NAMES)}), got {a.tolist()}")
    return a


def unreachable(episodes, task: str, why: str = "") -> ValueError:
    """The error of fixed episodes whose goal cannot be reached from their start (an edited file)."""
    ids = ", ".join(e.episode_id for e in episodes)
    return ValueError(f"the goal of episode {ids} is unreachable from its start{f' ({why})' if why else ''}; "
                      f"regenerate the episode set with crl-bench episodes --task {task}")
