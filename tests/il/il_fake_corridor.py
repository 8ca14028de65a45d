"""A tiny fake task env for the imitation-learning tests: a corridor with the goal N cells ahead.

The agent sees its position (every pixel = 20 * position); the instruction's one token says how far
the goal is (token ``1 + min(N, 6)``). The oracle moves forward (1) until the goal, then STOPs (0); turning
(2) keeps the position. STOP ends the episode.
"""

from __future__ import annotations

import torch
import torch.nn as nn


class PixelMeanEncoder(nn.Module):
    """Frozen stand-in encoder: the mean pixel value and a constant, ``(B, 2)``."""

    feature_dim = 2

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        m = x.mean(dim=(1, 2, 3))
        return torch.stack([m * 4.0, torch.ones_like(m)], dim=-1)


class FakeCorridor:
    """Fixed episodes with goal distances ``distances``; obs batched like a ``num_envs=1`` task env."""

    def __init__(self, distances=(1, 2, 3, 4)):
        self.distances = list(distances)
        self.steps_taken = 0

    @property
    def unwrapped(self):
        return self

    def _obs(self):
        rgb = torch.full((1, 4, 4, 3), min(20 * self.pos, 255), dtype=torch.uint8)
        ids = torch.zeros(1, 3, dtype=torch.long)
        ids[0, 0] = 1 + min(self.goal, 6)
        return {"rgb": rgb, "instruction": ids, "instruction_length": torch.ones(1, 1, dtype=torch.long)}

    def reset(self, seed=None, options=None):
        self.goal = self.distances[options["episode_index"]]
        self.pos = 0
        return self._obs(), {}

    def oracle_action(self):
        return torch.tensor([1 if self.pos < self.goal else 0])

    def step(self, action):
        self.steps_taken += 1
        a = int(action)
        if a == 1:
            self.pos += 1
        return self._obs(), 0.0, torch.tensor([a == 0]), torch.tensor([False]), {}
