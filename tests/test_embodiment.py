"""The embodiment on a hand-built grid: moves, collisions, turns, tilt limits, STOP."""

from __future__ import annotations

import numpy as np
import torch
from tolerance import elementwise_atol

from crl_bench.embodiment import LOOK_UP, MOVE_FORWARD, STOP, TURN_LEFT, AgentConfig, AgentState, GridBatch, step_agents
from crl_bench.scenes.geodesic import Grid


def corridor() -> GridBatch:
    nav = np.zeros((20, 40), dtype=bool)  # 1 m x 2 m at 5 cm, a wall at x = 1.0 m
    nav[5:15, 2:20] = True
    return GridBatch([Grid(nav, (0.0, 0.0), 0.05)], 0.05, "cpu")


def agent(x=0.4, heading=0.0) -> AgentState:
    a = AgentState.zeros(1, "cpu")
    a.position[0] = torch.tensor([x, 0.5])
    a.heading[0] = heading
    return a


def test_forward_moves_until_the_wall():
    grids, a, cfg = corridor(), agent(), AgentConfig()
    step_agents(a, torch.tensor([MOVE_FORWARD]), cfg, grids, stop_freezes=True)
    # float32: 0.4 + 0.25 cos(0), a few operations on values below 1 (tests/tolerance.py)
    assert torch.allclose(a.position[0], torch.tensor([0.65, 0.5]), rtol=0, atol=elementwise_atol(4, 1.0))
    assert not a.last_collision[0]
    step_agents(a, torch.tensor([MOVE_FORWARD]), cfg, grids, stop_freezes=True)
    step_agents(a, torch.tensor([MOVE_FORWARD]), cfg, grids, stop_freezes=True)  # 1.15 m: past the wall
    assert a.last_collision[0] and float(a.position[0, 0]) < 1.0
    assert abs(float(a.path_length[0]) - 0.5) < elementwise_atol(12, 1.0)  # two moves: a norm and a sum each


def test_turns_wrap_and_tilt_clips():
    grids, a, cfg = corridor(), agent(heading=np.pi - 0.1), AgentConfig()
    step_agents(a, torch.tensor([TURN_LEFT]), cfg, grids, stop_freezes=True)
    assert -np.pi <= float(a.heading[0]) < np.pi
    for _ in range(5):
        step_agents(a, torch.tensor([LOOK_UP]), cfg, grids, stop_freezes=True)
    assert abs(float(a.pitch[0]) - np.deg2rad(cfg.max_tilt)) < elementwise_atol(1, 1.0)  # clamped to float32(limit)


def test_stop_freezes_only_when_asked():
    grids, cfg = corridor(), AgentConfig()
    a = agent()
    step_agents(a, torch.tensor([STOP]), cfg, grids, stop_freezes=False)
    step_agents(a, torch.tensor([MOVE_FORWARD]), cfg, grids, stop_freezes=False)
    assert not a.called_stop[0] and float(a.position[0, 0]) > 0.6
    b = agent()
    step_agents(b, torch.tensor([STOP]), cfg, grids, stop_freezes=True)
    step_agents(b, torch.tensor([MOVE_FORWARD]), cfg, grids, stop_freezes=True)
    assert b.called_stop[0] and abs(float(b.position[0, 0]) - 0.4) < elementwise_atol(1, 1.0)  # float32(0.4)


def test_sliding_moves_a_blocked_step_along_the_wall():
    """allow_sliding (VLN-CE's habitat default): a step into the wall at x = 1.0 m at 30 degrees keeps
    its free y component (0.125 m) and still counts as a collision; head-on there is nothing to slide."""
    grids = corridor()
    for sliding, expect in ((True, [0.9, 0.625]), (False, [0.9, 0.5])):
        a = agent(x=0.9, heading=np.pi / 6)
        step_agents(a, torch.tensor([MOVE_FORWARD]), AgentConfig(allow_sliding=sliding), grids, stop_freezes=True)
        # float32: the step's components (cos, sin, a product) and one addition, values below 1
        tol = elementwise_atol(6, 1.0)
        assert torch.allclose(a.position[0], torch.tensor(expect), rtol=0, atol=tol) and a.last_collision[0]
        assert abs(float(a.path_length[0]) - (0.125 if sliding else 0.0)) < tol + elementwise_atol(4, 1.0)
    a = agent(x=0.9, heading=0.0)
    step_agents(a, torch.tensor([MOVE_FORWARD]), AgentConfig(allow_sliding=True), grids, stop_freezes=True)
    assert torch.equal(a.position[0], torch.tensor([0.9, 0.5])) and a.last_collision[0]  # exact: no move


def test_instructionnav_slides_and_the_other_tasks_do_not():
    from crl_bench.registry import task_class

    assert task_class("instructionnav").DEFAULT_AGENT_CONFIG.allow_sliding
    assert not any(task_class(t).DEFAULT_AGENT_CONFIG.allow_sliding for t in ("objectnav", "imagenav", "pointnav"))
