"""The oracle: the next action on the geodesic shortest path to the goal, for every env at once
(habitat-lab's ``ShortestPathFollower``, batched and on the occupancy grid).

It considers the 360/turn_angle headings reachable by turning and the collision-free forward steps
along them, picks the heading whose step lowers the geodesic distance most, and turns towards it
or moves. Where no single step makes progress (at corners and door jambs) it searches sequences of
up to ``max_lookahead`` steps and heads along the best one's first. It levels the camera first and
calls STOP once within the task's success distance.
"""

from __future__ import annotations

import numpy as np
import torch

from crl_bench.embodiment import LOOK_DOWN, LOOK_UP, MOVE_FORWARD, STOP, TURN_LEFT, TURN_RIGHT


class ShortestPathFollower:
    """The oracle of a navigation env (:class:`crl_bench.envs.nav_base.NavEnv` with a goal)."""

    def __init__(self, env, max_lookahead: int = 3):
        if not env.HAS_GOAL:
            raise ValueError(f"{env.TASK_NAME} has no goal, so no oracle")
        self.env = env
        self.max_lookahead = max_lookahead

    def get_next_action(self) -> torch.Tensor:
        """(N,) the next action of every env."""
        env, cfg = self.env, self.env.agent_cfg
        dev, n, grids = env.device, env.num_envs, env.grid_batch
        n_dirs = int(round(360.0 / cfg.turn_angle))
        k = torch.arange(n_dirs, device=dev)
        turns = torch.where(k <= n_dirs // 2, k, k - n_dirs)  # +: left turns, -: right turns
        heads = env.agent_heading[:, None] + turns[None, :] * np.deg2rad(cfg.turn_angle)
        step = cfg.forward_step * torch.stack([torch.cos(heads), torch.sin(heads)], dim=-1)  # (N, D, 2)
        env.load_full_goal_fields()  # the lookahead may leave a limited field
        d = env.distance_to_goal()
        field = env.goal_field

        def free(a, b):
            return grids.segment_free(a, b, cfg.collision_samples)

        # best[i, j]: lowest distance reachable by a sequence of steps starting along heading j
        best = torch.full((n, n_dirs), float("inf"), device=dev)
        start = env.agent_pos[:, None, :].expand(n, n_dirs, 2)
        pos, first = start + step, torch.arange(n_dirs, device=dev)[None, :].expand(n, n_dirs)
        alive = free(start, pos)
        for depth in range(self.max_lookahead):
            val = grids.lookup(field, pos).masked_fill(~alive, float("inf"))
            best = best.scatter_reduce(1, first, val, reduce="amin")
            if depth == self.max_lookahead - 1 or bool((best.min(dim=1).values < d - 1e-4).all()):
                break
            m = pos.shape[1]  # expand every frontier node along every heading
            nxt = pos[:, :, None, :] + step[:, None, :, :]  # (N, M, D, 2)
            ok = alive[:, :, None] & free(pos[:, :, None, :].expand(n, m, n_dirs, 2).reshape(n, m * n_dirs, 2),
                                          nxt.reshape(n, m * n_dirs, 2)).reshape(n, m, n_dirs)
            pos = nxt.reshape(n, m * n_dirs, 2)
            first = first[:, :, None].expand(n, m, n_dirs).reshape(n, m * n_dirs)
            alive = ok.reshape(n, m * n_dirs)
        score = best + 1e-3 * turns.abs()[None, :].float()  # prefer fewer turns among equals
        j = torch.argmin(score, dim=1)
        best_turn = turns[j]
        best_val = best[torch.arange(n, device=dev), j]
        action = torch.where(best_turn > 0, TURN_LEFT, TURN_RIGHT)
        action = torch.where(best_turn == 0, torch.full_like(action, MOVE_FORWARD), action)
        near = d < env.SUCCESS_DISTANCE
        stuck = ~(best_val < d - 1e-4)
        action = torch.where(near & (stuck | (d < env.SUCCESS_DISTANCE - 0.05)), torch.full_like(action, STOP), action)
        # level the camera before anything else
        action = torch.where(env.agent_pitch > 1e-3, torch.full_like(action, LOOK_DOWN), action)
        return torch.where(env.agent_pitch < -1e-3, torch.full_like(action, LOOK_UP), action)
