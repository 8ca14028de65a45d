"""Navigation metrics as pure functions over batched tensors (habitat-lab ``nav.py`` definitions).

- Success: STOP was called and the geodesic distance to the goal is below ``success_distance``.
  Ending near the goal without calling STOP is not success.
- SPL (Anderson et al. 2018): ``S * l / max(l, p)``, with ``l`` the geodesic distance from the
  start to the goal and ``p`` the length of the agent's path (sum of Euclidean step lengths).
- SoftSPL: ``max(0, 1 - d_T / l) * l / max(l, p)``, i.e. SPL with success replaced by progress.
- Coverage: number of distinct floor tiles (0.1 m cells) visited in an episode.
"""

from __future__ import annotations

import torch

GOAL_METRICS = ("success", "spl", "softspl", "distance_to_goal")
"""The metrics of a goal task (habitat's measures), in table order."""
COVERAGE_METRICS = ("tiles_visited",)
"""The metric of an exploration task: distinct floor tiles visited in the episode."""
TILE_SIZE = 0.1
"""Side (m) of the floor tiles that coverage counts."""


def success(called_stop: torch.Tensor, distance_to_goal: torch.Tensor, success_distance: float) -> torch.Tensor:
    """Bool tensor: STOP called while strictly closer than ``success_distance``."""
    return called_stop & (distance_to_goal < success_distance)


def spl(is_success: torch.Tensor, start_distance: torch.Tensor, path_length: torch.Tensor) -> torch.Tensor:
    """Success weighted by (normalised inverse) path length."""
    return is_success.float() * start_distance / torch.maximum(start_distance, path_length)


def softspl(distance_to_goal: torch.Tensor, start_distance: torch.Tensor, path_length: torch.Tensor) -> torch.Tensor:
    """SPL with success replaced by the progress ``max(0, 1 - d_T / l)``."""
    progress = torch.clamp(1.0 - distance_to_goal / start_distance, min=0.0)
    return progress * start_distance / torch.maximum(start_distance, path_length)


def tile_index(xy: torch.Tensor, tile_size: float = TILE_SIZE) -> torch.Tensor:
    """Integer tile coordinates (..., 2) of positions, rounding to the nearest ``tile_size``."""
    return torch.round(xy / tile_size).long()
