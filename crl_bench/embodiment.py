"""The embodiment of every crl-bench task: habitat's discrete actions moving a camera on a
kinematic body over a batch of occupancy grids.

Everything here is batched torch (N envs; no Python loop over envs), so the same code runs one env
on ``physx_cpu`` or hundreds on ``physx_cuda``. Moves that would leave the navigable area do not
happen (no sliding, as habitat's ObjectNav).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

STOP, MOVE_FORWARD, TURN_LEFT, TURN_RIGHT, LOOK_UP, LOOK_DOWN = range(6)
ACTION_NAMES = ("STOP", "MOVE_FORWARD", "TURN_LEFT", "TURN_RIGHT", "LOOK_UP", "LOOK_DOWN")
"""Habitat's action names, indexed by action id."""


@dataclass(frozen=True)
class AgentConfig:
    """The embodiment shared by every task (habitat's ObjectNav MP3D settings where they exist)."""

    forward_step: float = 0.25
    """MOVE_FORWARD distance (m)."""
    turn_angle: float = 30.0
    """TURN_LEFT/RIGHT angle (degrees)."""
    tilt_angle: float = 10.0
    """LOOK_UP/DOWN angle (degrees; the paper's text, the authors' code used 30)."""
    max_tilt: float | None = 30.0
    """Camera pitch is clipped to +-max_tilt degrees (None: no limit, the pitch wraps to [-180, 180))."""
    camera_height: float = 0.88
    """Camera height above the floor (m)."""
    hfov: float = 79.0
    """Horizontal field of view (degrees)."""
    collision_samples: int = 5
    """Points checked along each forward step for collision."""
    allow_sliding: bool = False
    """A blocked MOVE_FORWARD slides along the obstacle instead of staying put: the agent moves by
    the step's component along the x or the y axis (the longer of the two that is free; walls and
    furniture are axis-aligned), as habitat-sim's navmesh sliding does. habitat-lab's default
    (``SIMULATOR.HABITAT_SIM_V0.ALLOW_SLIDING: True``) and VLN-CE's (its ``vlnce_task.yaml`` keeps
    it); habitat's ObjectNav configs set False, our default. A slide still counts as a collision."""


DEFAULT_AGENT = AgentConfig()
"""The default embodiment (habitat's ObjectNav MP3D agent; every downstream task's)."""
AGENTS: dict[str, AgentConfig] = {
    "habitat_objectnav": DEFAULT_AGENT,
    "crl_authors": AgentConfig(tilt_angle=30.0, max_tilt=None, camera_height=1.25, hfov=90.0, allow_sliding=True),
}
"""Named embodiments a pretraining run can explore with (``PretrainConfig.agent``):
``habitat_objectnav``, the downstream tasks' agent; ``crl_authors``, the CRL authors' pretraining
agent (their habitat PointNav config in yilundu/crl: look up/down by 30 degrees with no limit,
camera at 1.25 m, hfov 90, sliding on; the paper's text says 10-degree tilts and is silent on the
rest)."""


def agent_config(name: str) -> AgentConfig:
    """The embodiment named ``name`` (:data:`AGENTS`); ValueError naming the valid names."""
    if name not in AGENTS:
        raise ValueError(f"unknown agent {name!r}; valid agents: {', '.join(AGENTS)}")
    return AGENTS[name]


class GridBatch:
    """The navigability grids of N envs, zero-padded to one (N, H, W) tensor, with batched queries.

    Cell ``(iy, ix)`` of every grid covers ``[ix*res, (ix+1)*res) x [iy*res, (iy+1)*res)`` in the
    house frame (:class:`crl_bench.scenes.geodesic.Grid` with origin 0); outside a grid is not
    navigable.
    """

    def __init__(self, grids, resolution: float, device):
        self.shape = (len(grids), max(g.nav.shape[0] for g in grids), max(g.nav.shape[1] for g in grids))
        nav = np.zeros(self.shape, dtype=bool)
        for i, g in enumerate(grids):
            nav[i, : g.nav.shape[0], : g.nav.shape[1]] = g.nav
        self.nav = torch.as_tensor(nav, device=device)
        self.resolution = resolution
        self.device = device

    def navigable(self, pts: torch.Tensor) -> torch.Tensor:
        """Navigability of world points (N, K, 2) in each env's grid."""
        n, h, w = self.nav.shape
        ix = torch.floor(pts[..., 0] / self.resolution).long()
        iy = torch.floor(pts[..., 1] / self.resolution).long()
        inside = (ix >= 0) & (iy >= 0) & (ix < w) & (iy < h)
        env = torch.arange(n, device=self.device)[:, None].expand_as(ix)
        return self.nav[env, iy.clamp(0, h - 1), ix.clamp(0, w - 1)] & inside

    def segment_free(self, start: torch.Tensor, end: torch.Tensor, samples: int) -> torch.Tensor:
        """(N, M) True where each of ``samples`` points along the segments (N, M, 2) start->end
        (the start excluded, the end included) is navigable."""
        n, m, _ = start.shape
        ts = torch.linspace(0.0, 1.0, samples + 1, device=self.device)[1:]
        pts = start[:, :, None, :] + ts[None, None, :, None] * (end - start)[:, :, None, :]
        return self.navigable(pts.reshape(n, m * samples, 2)).reshape(n, m, samples).all(dim=2)

    def lookup(self, field: torch.Tensor, xy: torch.Tensor) -> torch.Tensor:
        """Values (N, M) of a per-env grid field (N, H, W) at world positions (N, M, 2) (nearest cell)."""
        n, h, w = field.shape
        ix = torch.floor(xy[..., 0] / self.resolution).long().clamp(0, w - 1)
        iy = torch.floor(xy[..., 1] / self.resolution).long().clamp(0, h - 1)
        env = torch.arange(n, device=self.device)[:, None].expand_as(ix)
        return field[env, iy, ix]


@dataclass
class AgentState:
    """The batched state (N envs) of the agents: what a step changes and a state dict restores."""

    position: torch.Tensor
    """(N, 2) planar position (m, house frame)."""
    heading: torch.Tensor
    """(N,) heading (rad, counter-clockwise from +x), in [-pi, pi)."""
    pitch: torch.Tensor
    """(N,) camera pitch (rad, positive looks up)."""
    path_length: torch.Tensor
    """(N,) metres walked this episode."""
    called_stop: torch.Tensor
    """(N,) bool: STOP was called (the agent no longer moves)."""
    last_collision: torch.Tensor
    """(N,) bool: the last MOVE_FORWARD was blocked."""

    @classmethod
    def zeros(cls, n: int, device) -> AgentState:
        """N agents at the origin."""
        z = torch.zeros(n, device=device)
        b = torch.zeros(n, dtype=torch.bool, device=device)
        return cls(torch.zeros(n, 2, device=device), z.clone(), z.clone(), z.clone(), b.clone(), b.clone())


def _slide(position: torch.Tensor, target: torch.Tensor, grids: GridBatch, cfg: AgentConfig) -> torch.Tensor:
    """Where a blocked forward step from ``position`` towards ``target`` (N, 2) slides to
    (:attr:`AgentConfig.allow_sliding`): the longer free axis component of the step, else no move."""
    d = target - position
    zero = torch.zeros_like(d[:, 0])
    along = torch.stack([torch.stack([d[:, 0], zero], -1), torch.stack([zero, d[:, 1]], -1)], dim=1)  # (N, 2, 2)
    free = grids.segment_free(position[:, None].expand(-1, 2, -1), position[:, None] + along, cfg.collision_samples)
    length = torch.where(free, along.abs().amax(dim=-1), torch.full_like(free, -1.0, dtype=d.dtype))
    best = length.argmax(dim=1)
    step = along[torch.arange(len(d), device=d.device), best]
    return torch.where((length.amax(dim=1) > 0)[:, None], position + step, position)


def step_agents(state: AgentState, action: torch.Tensor, cfg: AgentConfig, grids: GridBatch,
                stop_freezes: bool) -> None:
    """Apply one action per env (N,) to ``state`` in place: forward moves that stay navigable,
    turns (heading wrapped to [-pi, pi)), tilts clipped to ``cfg.max_tilt``. Agents that called
    STOP do not move; with ``stop_freezes`` STOP sets ``called_stop``."""
    dev = action.device
    t, p = np.deg2rad(cfg.turn_angle), np.deg2rad(cfg.tilt_angle)
    turn_table = torch.tensor([0.0, 0.0, t, -t, 0.0, 0.0], device=dev, dtype=torch.float32)
    tilt_table = torch.tensor([0.0, 0.0, 0.0, 0.0, p, -p], device=dev, dtype=torch.float32)
    active = ~state.called_stop
    fwd = (action == MOVE_FORWARD) & active
    ok = torch.ones_like(fwd)
    if bool(fwd.any()):  # one host sync; skips the collision check on turn-only steps
        target = state.position + cfg.forward_step * torch.stack(
            [torch.cos(state.heading), torch.sin(state.heading)], dim=-1)
        ok = grids.segment_free(state.position[:, None], target[:, None], cfg.collision_samples)[:, 0]
        new_pos = torch.where((fwd & ok)[:, None], target, state.position)
        if cfg.allow_sliding:
            new_pos = torch.where((fwd & ~ok)[:, None], _slide(state.position, target, grids, cfg), new_pos)
        state.path_length = state.path_length + torch.linalg.norm(new_pos - state.position, dim=-1)
        state.position = new_pos
    live = active.float()
    turn = turn_table[action] * live
    wrapped = torch.remainder(state.heading + turn + np.pi, 2 * np.pi) - np.pi
    state.heading = torch.where(turn != 0, wrapped, state.heading)  # no drift when not turning
    pitch = state.pitch + tilt_table[action] * live
    if cfg.max_tilt is None:  # no limit: the camera turns over (wrapped to [-pi, pi))
        state.pitch = torch.where(pitch != state.pitch, torch.remainder(pitch + np.pi, 2 * np.pi) - np.pi, pitch)
    else:
        lim = np.deg2rad(cfg.max_tilt)
        state.pitch = torch.clamp(pitch, -lim, lim)
    if stop_freezes:
        state.called_stop = state.called_stop | (action == STOP)
    state.last_collision = fwd & ~ok
