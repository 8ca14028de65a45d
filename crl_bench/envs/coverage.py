"""Exploration coverage of an episode, batched over envs: where the agent went, what it saw.

Every navigation env keeps these for the episode in flight (``info[name]``, (N,) tensors, and so
``info["episode"]`` at an episode's end). Each is defined on the house's occupancy grid (5 cm):

- ``endpoint_tiles``: distinct 0.1 m tiles of the agent's position after each step (rounded to the
  nearest 0.1 m): the CRL authors' "tiles explored" (their ``habitat_baselines/my_sensors.py``
  rounds the position to 0.1 m after every step and counts distinct keys per episode; the paper's
  text, "0.01 x 0.01 tiles ... as measured by x, y position"). A 0.25 m forward step is longer
  than a tile, so every unblocked forward move adds one unless it ends within 5 cm of an earlier
  end point: the count follows how often a policy moves more than where it goes.
- ``swept_cells_1m``, ``swept_cells_0p5m``: distinct 1 m (0.5 m) floor cells the path crossed,
  every cell along each move (the segment sampled every :data:`SWEEP_SPACING`), not only end
  points; ``swept_share_1m``: over the house's navigable 1 m cells (those holding navigable floor).
  Re-walking a room a few centimetres off an earlier path adds nothing.
- ``seen_area`` (m²) and ``seen_share``: navigable floor that entered the camera's horizontal field
  of view within :data:`SEEN_RANGE` (3.2 m) with no wall in between, and its share of the house's
  navigable floor: Active Neural SLAM's coverage and %Cov (Chaplot et al., ICLR 2020: a traversable
  point counts once it was in view and < 3.2 m away, ``vision_range`` 64 cells x 5 cm; habitat-lab's
  fog of war draws the same with 5 m). Sight is cast on the plan: rays across the field of view
  stop at the first wall cell; furniture does not block them (it is low), the camera's pitch is
  ignored (as on ANS's 2-D map). "Navigable" is the agent's navigable area (its centre's free floor,
  largest connected region), the same every distance is measured on.
- ``rooms_entered`` and ``rooms_share``: rooms whose floor the agent's position was on, of the
  house's rooms.
- ``categories_seen``: object categories with a footprint cell on a visible ray (same sight).

The per-episode masks are part of the env state (:mod:`crl_bench.envs.state`), so a restored or
resumed episode keeps counting where it was.
"""

from __future__ import annotations

import math

import numpy as np
import torch

from crl_bench.metrics import COVERAGE_METRICS, TILE_SIZE, tile_index  # noqa: F401  (the names, defined there)

SEEN_RANGE = 3.2
"""Range (m) within which floor in view counts as seen (Active Neural SLAM's 64 cells of 5 cm)."""
SWEEP_SPACING = 0.025
"""Spacing (m) of the points sampled along each move for the swept cells (half a grid cell)."""
STATE_KEYS = ("visited", "swept_1m", "swept_0p5m", "seen", "rooms_seen", "objects_seen")
"""The per-episode masks in the env state (``visited``: the endpoint tiles)."""


class HouseMaps:
    """Static per-house grids of N envs padded to one shape: navigable floor, walls (for sight),
    room ids and object ids per 5 cm cell, object categories, and the totals shares divide by."""

    def __init__(self, houses, grids, resolution: float, categories: list[str], device):
        h = max(g.nav.shape[0] for g in grids)
        w = max(g.nav.shape[1] for g in grids)
        n = len(houses)
        nav = np.zeros((n, h, w), bool)
        wall = np.ones((n, h, w), bool)  # outside a house blocks sight
        room = np.full((n, h, w), -1, np.int16)
        obj = np.full((n, h, w), -1, np.int16)
        n_obj = max([len(house.objects) for house in houses] + [1])
        n_room = max(len(house.rooms) for house in houses)
        obj_cat = np.full((n, n_obj), -1, np.int64)
        cat_index = {c: k for k, c in enumerate(categories)}
        ys, xs = (np.arange(h) + 0.5) * resolution, (np.arange(w) + 0.5) * resolution  # cell centres
        for i, (house, g) in enumerate(zip(houses, grids)):
            gh, gw = g.nav.shape
            nav[i, :gh, :gw] = g.nav
            wall[i, :gh, :gw] = ~house.wall_free
            for r in house.rooms:
                x0, y0, x1, y1 = r.bounds
                sel_y, sel_x = (ys >= y0) & (ys <= y1), (xs >= x0) & (xs <= x1)
                room[i][np.ix_(sel_y, sel_x)] = r.id
            for o in house.objects:
                (x, y), (hx, hy) = o.position, o.half_extent
                sel_y, sel_x = (ys >= y - hy) & (ys <= y + hy), (xs >= x - hx) & (xs <= x + hx)
                obj[i][np.ix_(sel_y, sel_x)] = o.id
                obj_cat[i, o.id] = cat_index[o.category]
        self.resolution = resolution
        self.nav = torch.as_tensor(nav, device=device)
        self.pad = math.ceil(SEEN_RANGE / resolution) + 1
        """Cells of wall around ``wall_padded``: a ray from inside a house never indexes past it."""
        self.wall_padded = torch.nn.functional.pad(torch.as_tensor(wall, device=device), (self.pad,) * 4, value=True)
        """(N, H + 2 pad, W + 2 pad) bool: walls (and outside the house), blocking sight."""
        self.room = torch.as_tensor(room.astype(np.int64), device=device)
        self.obj = torch.as_tensor(obj.astype(np.int64), device=device)
        self.obj_category = torch.as_tensor(obj_cat, device=device)
        self.num_categories = len(categories)
        self.nav_area = self.nav.flatten(1).sum(1).float() * resolution ** 2
        """(N,) navigable floor (m²) of each house."""
        self.nav_cells_1m = _coarse(self.nav, round(1.0 / resolution)).flatten(1).sum(1).float()
        """(N,) 1 m cells holding navigable floor."""
        self.num_rooms = torch.tensor([len(house.rooms) for house in houses], device=device, dtype=torch.float32)
        self.max_rooms, self.max_objects = n_room, n_obj
        self.tiles = int(np.ceil(max(h, w) * resolution / TILE_SIZE)) + 2
        """Side of the endpoint-tile mask (tiles per house side, and a margin)."""

    def cells(self, xy: torch.Tensor, cell: float, shape: tuple[int, int] | None = None):
        """Indices (iy, ix) of the ``cell``-sized cells of points (N, ..., 2) in a grid of ``shape``
        (default: this grid's), clamped into it, and whether each point is inside it."""
        h, w = self.nav.shape[1:] if shape is None else shape
        ix, iy = torch.floor(xy[..., 0] / cell).long(), torch.floor(xy[..., 1] / cell).long()
        inside = (ix >= 0) & (iy >= 0) & (ix < w) & (iy < h)
        return iy.clamp(0, h - 1), ix.clamp(0, w - 1), inside


class Coverage:
    """The coverage of the episodes in flight of N envs (module doc): :meth:`reset` at an episode's
    start, :meth:`update` after every step, :meth:`metrics` for ``info``."""

    def __init__(self, maps: HouseMaps, hfov_deg: float, max_move: float = 0.25):
        self.maps = maps
        dev = maps.nav.device
        n, h, w = maps.nav.shape
        self.hfov = math.radians(hfov_deg)
        res = maps.resolution
        # rays one cell apart at SEEN_RANGE, each sampled every cell: 2% more floor in all than an
        # exact line of sight to each cell's centre finds (12 poses in 4 val houses; up to 13% more
        # on a pose that sees little): cells at the range's and the view's edges and beside walls,
        # which a sample touches and a centre misses (tests/envs/test_coverage.py)
        self.ray_angles = torch.linspace(-self.hfov / 2, self.hfov / 2, math.ceil(self.hfov * SEEN_RANGE / res) + 1,
                                         device=dev)
        self.ray_steps = torch.arange(1, math.floor(SEEN_RANGE / res) + 1, device=dev) * res
        self.sweep_ts = torch.linspace(0.0, 1.0, math.ceil(max_move / SWEEP_SPACING) + 1, device=dev)
        """Where along a move (0: its start, 1: its end) the swept cells are sampled."""
        self.visited = torch.zeros(n, maps.tiles, maps.tiles, dtype=torch.bool, device=dev)
        s1, s05 = (math.ceil(max(h, w) * res / cell) for cell in (1.0, 0.5))
        self.swept_1m = torch.zeros(n, s1, s1, dtype=torch.bool, device=dev)
        self.swept_0p5m = torch.zeros(n, s05, s05, dtype=torch.bool, device=dev)
        self.seen = torch.zeros(n, h, w, dtype=torch.bool, device=dev)
        self.rooms_seen = torch.zeros(n, maps.max_rooms, dtype=torch.bool, device=dev)
        self.objects_seen = torch.zeros(n, maps.max_objects, dtype=torch.bool, device=dev)
        self._last: tuple[torch.Tensor, torch.Tensor] | None = None
        """The position and heading of the last :meth:`update`: a step that changes neither (a
        blocked move, a look up or down) adds nothing, and one that keeps the position (a turn)
        adds only what comes into view."""
        self._metrics: dict[str, torch.Tensor] | None = None

    def reset(self, env_idx: torch.Tensor) -> None:
        """Clear the masks of the envs ``env_idx`` (a new episode)."""
        for k in STATE_KEYS:
            getattr(self, k)[env_idx] = False
        self.invalidate()

    def invalidate(self) -> None:
        """Forget the last update's pose and metrics (the masks were changed from outside: a reset, a
        restored state): the next :meth:`update` counts everything again."""
        self._last, self._metrics = None, None

    @torch.no_grad()
    def update(self, prev: torch.Tensor, pos: torch.Tensor, heading: torch.Tensor) -> None:
        """Count the step of every env from ``prev`` to ``pos`` (N, 2; at most ``max_move`` apart),
        ending at ``heading`` (N,). The parts a step cannot change are skipped (the masks only
        grow, and the same pose marks the same cells): all of it where no env's pose changed since
        the last update, the path (tiles, swept cells, rooms) where no env's position did."""
        last = self._last
        same_pos = last is not None and torch.equal(last[0], pos) and torch.equal(prev, pos)
        if same_pos and torch.equal(last[1], heading):
            return
        self._last, self._metrics = (pos.clone(), heading.clone()), None
        m = self.maps
        n = pos.shape[0]
        env = torch.arange(n, device=pos.device)
        if not same_pos:
            self._update_path(env, prev, pos)
        # sight: rays across the field of view, stopped by the first wall cell
        ang = heading[:, None] + self.ray_angles[None, :]  # (N, R)
        d = torch.stack([torch.cos(ang), torch.sin(ang)], dim=-1)  # (N, R, 2)
        ray = pos[:, None, None, :] + self.ray_steps[None, None, :, None] * d[:, :, None, :]  # (N, R, S, 2)
        p, (h, w), (hp, wp) = m.pad, m.nav.shape[1:], m.wall_padded.shape[1:]
        ix = (ray[..., 0] / m.resolution + p).long()  # >= 0: truncation is floor
        iy = (ray[..., 1] / m.resolution + p).long()
        at = _flat(env[:, None, None], iy, ix, hp, wp)
        blocked = m.wall_padded.view(-1).index_select(0, at.view(-1)).view(at.shape)
        visible = torch.cumprod((~blocked).to(torch.uint8), dim=-1).bool()
        # a visible sample is inside its house (the house's walls stop every ray)
        cell = _flat(env[:, None, None], iy - p, ix - p, h, w)[visible]
        self.seen.view(-1).index_fill_(0, cell, True)
        obj = m.obj.view(-1).index_select(0, cell)
        hit = obj >= 0
        self.objects_seen.view(-1).index_fill_(0, (cell // (h * w) * m.max_objects + obj)[hit], True)

    def _update_path(self, env: torch.Tensor, prev: torch.Tensor, pos: torch.Tensor) -> None:
        """The end-point tile, the swept cells and the room of each env's move from ``prev`` to ``pos``."""
        m = self.maps
        t = self.visited.shape[1]
        tiles = tile_index(pos).clamp(0, t - 1)
        self.visited.view(-1).index_fill_(0, _flat(env, tiles[:, 1], tiles[:, 0], t, t), True)
        # swept cells: points along the move, both ends included (a move is at most max_move long)
        pts = prev[:, None, :] + self.sweep_ts[None, :, None] * (pos - prev)[:, None, :]  # (N, K, 2)
        for mask, cell in ((self.swept_1m, 1.0), (self.swept_0p5m, 0.5)):
            iy, ix, _ = m.cells(pts, cell, mask.shape[1:])  # the path is on the house's floor: inside
            mask.view(-1).index_fill_(0, _flat(env[:, None], iy, ix, *mask.shape[1:]).view(-1), True)
        # rooms: the room under the agent (-1 on a wall line: none)
        iy, ix, _ = m.cells(pos, m.resolution)
        room = m.room.view(-1).index_select(0, _flat(env, iy, ix, *m.room.shape[1:]))
        k = room.clamp(min=0)
        self.rooms_seen[env, k] = self.rooms_seen[env, k] | (room >= 0)

    def metrics(self) -> dict[str, torch.Tensor]:
        """The coverage metrics (N,) of the episodes so far (:data:`COVERAGE_METRICS`; computed
        again only after an update changed the masks)."""
        if self._metrics is None:
            self._metrics = self._compute_metrics()
        return {k: v.clone() for k, v in self._metrics.items()}

    def _compute_metrics(self) -> dict[str, torch.Tensor]:
        m = self.maps
        swept_1m = self.swept_1m.flatten(1).sum(1).float()
        seen_area = (self.seen & m.nav).flatten(1).sum(1).float() * m.resolution ** 2
        rooms = self.rooms_seen.sum(1).float()
        seen_cat = torch.zeros(self.seen.shape[0], m.num_categories + 1, dtype=torch.bool, device=self.seen.device)
        cat = torch.where(self.objects_seen, m.obj_category, -1)  # -1 (not seen, or no object) -> the spare column
        seen_cat.scatter_(1, torch.where(cat >= 0, cat, m.num_categories), True)
        return {"endpoint_tiles": self.visited.flatten(1).sum(1).float(),
                "swept_cells_1m": swept_1m,
                "swept_cells_0p5m": self.swept_0p5m.flatten(1).sum(1).float(),
                "swept_share_1m": swept_1m / m.nav_cells_1m.clamp(min=1.0),
                "seen_area": seen_area,
                "seen_share": seen_area / m.nav_area.clamp(min=m.resolution ** 2),
                "rooms_entered": rooms,
                "rooms_share": rooms / m.num_rooms.clamp(min=1.0),
                "categories_seen": seen_cat[:, :-1].sum(1).float()}


def _flat(env: torch.Tensor, iy: torch.Tensor, ix: torch.Tensor, h: int, w: int) -> torch.Tensor:
    """Indices into a flattened (N, h, w) grid of the cells (iy, ix) of envs ``env`` (broadcast)."""
    return env * (h * w) + iy * w + ix


def _coarse(mask: torch.Tensor, factor: int) -> torch.Tensor:
    """(N, H, W) bool -> (N, ceil(H/f), ceil(W/f)): a coarse cell is True where any of its cells is."""
    n, h, w = mask.shape
    ph, pw = -h % factor, -w % factor
    padded = torch.nn.functional.pad(mask.float()[:, None], (0, pw, 0, ph))
    return torch.nn.functional.max_pool2d(padded, factor)[:, 0] > 0
