"""The goal distance fields of a navigation env's episodes (a mixin of :class:`NavEnv`): each env's
field in the batched tensor (:class:`~crl_bench.scenes.goal_fields.GoalFieldBatch`), loaded at reset,
made full when an agent leaves a limited one, read for the geodesic distance to the goal."""

from __future__ import annotations

import torch

from crl_bench.envs.checks import unreachable


class GoalFieldsMixin:
    """Goal fields and distances of :class:`crl_bench.envs.nav_base.NavEnv`."""

    def _set_goal_field(self, i: int, limit: float | None = None) -> None:
        """Load env ``i``'s goal field (limited to ``limit`` unless the full one is cached)."""
        try:
            self.goal_field_batch.set(i, self.houses[i], self.grids[i], self.current_episodes[i].goal, limit)
        except ValueError as e:  # a goal off the navigable area (a hand-edited episode file)
            raise unreachable([self.current_episodes[i]], self.TASK_NAME, str(e)) from None

    def load_full_goal_fields(self) -> None:
        """Replace every env's limited goal field by the full one (what the oracle's lookahead needs)."""
        self.goal_field_batch.load_full()

    @property
    def goal_field(self) -> torch.Tensor:
        """(N, H, W) geodesic distance to each env's goal (:class:`GoalFieldBatch`)."""
        return self.goal_field_batch.tensor

    @property
    def _limited_fields(self) -> set[int]:
        return self.goal_field_batch.limited

    def distance_to_goal(self) -> torch.Tensor:
        """(N,) geodesic distance of each agent to its goal."""
        return self.goal_field_batch.distance(self.agent_pos)
