"""The oracle: the next action on the geodesic shortest path to the goal, for every env at once
(habitat-lab's ``ShortestPathFollower``, batched and on the occupancy grid).

It considers the 360/turn_angle headings reachable by turning and the collision-free forward steps
along them, picks the heading whose step lowers the geodesic distance most, and turns towards it
or moves. Where no single step makes progress (at corners and door jambs) it searches sequences of
up to ``max_lookahead`` steps and heads along the best one's first. It levels the camera first and
calls STOP once within the task's ``ORACLE_GOAL_RADIUS`` (default: its success distance).

:func:`oracle_path` runs the same follower without a scene or renderer, from an episode's start:
the reference path of InstructionNav (VLN-CE's ground-truth paths are its expert's positions).
"""

from __future__ import annotations

import numpy as np
import torch

from crl_bench.embodiment import (
    DEFAULT_AGENT,
    LOOK_DOWN,
    LOOK_UP,
    MOVE_FORWARD,
    STOP,
    TURN_LEFT,
    TURN_RIGHT,
    AgentConfig,
    AgentState,
    GridBatch,
    step_agents,
)
from crl_bench.envs.goals import GoalFieldsMixin
from crl_bench.scenes.goal_fields import GoalFieldBatch, GoalFields


def goal_radius(env) -> float:
    """Where the oracle of ``env`` (or of its class) calls STOP."""
    return env.SUCCESS_DISTANCE if env.ORACLE_GOAL_RADIUS is None else env.ORACLE_GOAL_RADIUS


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
        radius = goal_radius(env)
        near = d < radius
        stuck = ~(best_val < d - 1e-4)
        action = torch.where(near & (stuck | (d < radius - 0.05)), torch.full_like(action, STOP), action)
        # level the camera before anything else
        action = torch.where(env.agent_pitch > 1e-3, torch.full_like(action, LOOK_DOWN), action)
        return torch.where(env.agent_pitch < -1e-3, torch.full_like(action, LOOK_UP), action)



class _Walker(GoalFieldsMixin):
    """One agent in one house without a scene or renderer: what :class:`ShortestPathFollower` reads
    of an env, built from the same parts (grid batch, goal field batch, agent state) on the CPU."""

    HAS_GOAL = True

    def __init__(self, task_cls, house, grid, goal: dict, position, heading: float, agent_cfg: AgentConfig):
        self.TASK_NAME, self.SUCCESS_DISTANCE = task_cls.TASK_NAME, task_cls.SUCCESS_DISTANCE
        self.ORACLE_GOAL_RADIUS = task_cls.ORACLE_GOAL_RADIUS
        self.device, self.num_envs, self.agent_cfg = torch.device("cpu"), 1, agent_cfg
        self.grid_batch = GridBatch([grid], house.config.grid_resolution, self.device)
        self.goal_field_batch = GoalFieldBatch(GoalFields(task_cls.goal_cells, task_cls.AGENT_RADIUS), self.grid_batch)
        self.goal_field_batch.set(0, house, grid, goal)
        self.agent_state = AgentState.zeros(1, self.device)
        self.agent_state.position[0] = torch.tensor(position, dtype=torch.float32)
        self.agent_state.heading[0] = float(heading)

    agent_pos = property(lambda self: self.agent_state.position)
    agent_heading = property(lambda self: self.agent_state.heading)
    agent_pitch = property(lambda self: self.agent_state.pitch)


def oracle_path(task_cls, house, grid, goal: dict, start_position, start_heading: float, max_steps: int,
                agent_cfg: AgentConfig = DEFAULT_AGENT) -> tuple[np.ndarray, list[int]] | None:
    """The oracle's walk in an episode of ``task_cls`` as the env would play it: its positions (K, 2)
    (the start, then each position that differs from the last, as VLN-CE records paths) and its
    actions up to and including STOP; None if it does not call STOP within ``max_steps``."""
    walker = _Walker(task_cls, house, grid, goal, start_position, start_heading, agent_cfg)
    follower = ShortestPathFollower(walker)
    positions, actions = [walker.agent_pos[0].clone()], []
    for _ in range(max_steps):
        action = follower.get_next_action()
        actions.append(int(action[0]))
        step_agents(walker.agent_state, action, agent_cfg, walker.grid_batch, stop_freezes=True)
        if actions[-1] == STOP:
            return torch.stack(positions).double().numpy(), actions
        if not torch.equal(walker.agent_pos[0], positions[-1]):
            positions.append(walker.agent_pos[0].clone())
    return None
