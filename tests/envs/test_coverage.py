"""The coverage metrics (crl_bench.envs.coverage) on cases whose answer is known: a hand-made room
with a wall, and real houses against a brute-force line of sight."""

from __future__ import annotations

import math
from types import SimpleNamespace

import gymnasium as gym
import numpy as np
import pytest
import torch

import crl_bench.tasks  # noqa: F401  (registers the tasks)
from crl_bench.envs.coverage import SEEN_RANGE, Coverage, HouseMaps
from crl_bench.metrics import COVERAGE_METRICS
from crl_bench.scenes.furniture import CATEGORIES

RES = 0.05


def _maps(inner_wall_x: float | None = None, size: float = 4.0, bed=(3.0, 2.0)) -> HouseMaps:
    """A size x size m house with 10 cm outer walls, optionally a wall without a door at x =
    ``inner_wall_x`` (two rooms), and one bed; navigable: all floor off the walls."""
    n = round(size / RES)
    wall_free = np.ones((n, n), bool)
    wall_free[:2], wall_free[-2:], wall_free[:, :2], wall_free[:, -2:] = False, False, False, False
    rooms = [SimpleNamespace(id=0, bounds=(0.0, 0.0, size, size))]
    if inner_wall_x is not None:
        k = round(inner_wall_x / RES)
        wall_free[:, k - 1:k + 1] = False
        rooms = [SimpleNamespace(id=0, bounds=(0.0, 0.0, inner_wall_x, size)),
                 SimpleNamespace(id=1, bounds=(inner_wall_x, 0.0, size, size))]
    objects = [SimpleNamespace(id=0, category="bed", position=bed, half_extent=(0.3, 0.3))]
    house = SimpleNamespace(wall_free=wall_free, rooms=rooms, objects=objects)
    return HouseMaps([house], [SimpleNamespace(nav=wall_free.copy())], RES, list(CATEGORIES), "cpu")


def _at(cov: Coverage, x: float, y: float, heading: float = 0.0, prev=None) -> dict:
    pos = torch.tensor([[x, y]])
    cov.update(pos if prev is None else torch.tensor([prev]), pos, torch.tensor([heading]))
    return {k: float(v[0]) for k, v in cov.metrics().items()}


def test_metric_names_and_order():
    cov = Coverage(_maps(), 79.0)
    assert tuple(cov.metrics()) == COVERAGE_METRICS


def test_re_walking_a_path_a_few_centimetres_off_adds_tiles_but_no_swept_floor():
    """The case the endpoint tiles get wrong: the same 3 m walked twice, 10 cm apart."""
    cov = Coverage(_maps(), 79.0)
    xs = [0.5 + 0.25 * k for k in range(13)]  # 0.5 .. 3.5 m in 0.25 m steps
    m = _at(cov, xs[0], 2.0)
    for a, b in zip(xs, xs[1:]):
        m = _at(cov, b, 2.0, prev=(a, 2.0))
    assert m["endpoint_tiles"] == 13
    assert m["swept_cells_1m"] == 4 and m["swept_cells_0p5m"] == 7  # x cells 0-3 and 1-7, one row
    m = _at(cov, 3.5, 2.1)  # moved aside (no sweep), then back along y = 2.1
    for a, b in zip(xs[::-1], xs[::-1][1:]):
        m = _at(cov, b, 2.1, prev=(a, 2.1))
    assert m["endpoint_tiles"] == 26  # every end point is a new 0.1 m tile ...
    assert m["swept_cells_1m"] == 4 and m["swept_cells_0p5m"] == 7  # ... on floor already swept
    assert m["swept_share_1m"] == 4 / 16  # of the house's 16 navigable 1 m cells


def test_a_wall_blocks_sight_and_hides_what_is_behind_it():
    maps = _maps(inner_wall_x=2.0)
    cov = Coverage(maps, 79.0)
    m = _at(cov, 1.0, 2.0, heading=0.0)  # facing the wall, the bed behind it
    seen_x = (cov.seen[0].nonzero()[:, 1].float() + 0.5) * RES
    assert seen_x.max() < 1.95 and m["categories_seen"] == 0 and m["seen_area"] > 0.5
    assert m["rooms_entered"] == 1 and m["rooms_share"] == 0.5
    m = _at(cov, 1.0, 2.0, heading=math.pi)  # turning round sees more of the left room only
    assert ((cov.seen[0].nonzero()[:, 1].float() + 0.5) * RES).max() < 1.95
    m = _at(cov, 2.5, 2.0, heading=0.0)  # in the right room, facing the bed
    assert m["categories_seen"] == 1 and m["rooms_entered"] == 2 and m["rooms_share"] == 1.0


def test_a_full_turn_in_the_open_sees_the_disc_of_the_seen_range():
    maps = _maps(size=8.0, bed=(7.0, 7.0))
    cov = Coverage(maps, 79.0)
    for k in range(12):  # 12 x 30 degrees: a full turn at the centre
        m = _at(cov, 4.0, 4.0, heading=k * math.pi / 6)
    disc = math.pi * SEEN_RANGE ** 2
    assert 0.97 * disc <= m["seen_area"] <= 1.05 * disc, m["seen_area"]  # cells the range's edge touches
    assert m["endpoint_tiles"] == 1 and m["swept_cells_1m"] == 1
    assert m["seen_share"] == pytest.approx(m["seen_area"] / float(maps.nav_area[0]), rel=1e-6)  # float32: a division


def _brute_seen(maps: HouseMaps, pos: np.ndarray, heading: float, hfov: float) -> np.ndarray:
    """Navigable cells whose centre is within range and the field of view, with no wall cell on the
    segment to it (sampled every 5 mm): an exact line of sight, independent of the rays."""
    nav, wall = maps.nav[0].numpy(), maps.wall_padded[0].numpy()
    p = maps.pad
    cy, cx = np.nonzero(nav)
    centres = (np.stack([cx, cy], 1) + 0.5) * RES
    d = centres - pos
    dist = np.linalg.norm(d, axis=1)
    ang = (np.arctan2(d[:, 1], d[:, 0]) - heading + np.pi) % (2 * np.pi) - np.pi
    cand = (dist <= SEEN_RANGE) & (np.abs(ang) <= hfov / 2)
    out = np.zeros_like(nav)
    for (y, x), c in zip(zip(cy[cand], cx[cand]), centres[cand]):
        ts = np.linspace(0, 1, max(2, int(np.linalg.norm(c - pos) / 0.005)))[:-1]
        pts = pos + ts[:, None] * (c - pos)
        ix, iy = np.floor(pts[:, 0] / RES).astype(int) + p, np.floor(pts[:, 1] / RES).astype(int) + p
        out[y, x] = not wall[iy, ix].any()
    return out


def test_seen_floor_in_real_houses_matches_an_exact_line_of_sight():
    env = gym.make("CRL-Explore-v0", split="val", episodes="fixed", image_size=32)
    try:
        base = env.unwrapped
        ratios = []
        for k in (0, 7, 15):
            env.reset(seed=0, options={"episode_index": k})
            cov, hfov = base.coverage, math.radians(base.agent_cfg.hfov)
            pos, heading = base.agent_pos[0].numpy().astype(np.float64), float(base.agent_heading[0])
            brute = _brute_seen(cov.maps, pos, heading, hfov)
            seen = (cov.seen[0] & cov.maps.nav[0]).numpy()
            assert brute.sum() > 50
            ratios.append(seen.sum() / brute.sum())
            assert (seen & brute).sum() >= 0.97 * brute.sum()  # the rays find what the exact sight finds ...
            # ... and what they add is at the edges: nothing beyond the range's edge cells
            extra = np.argwhere(seen & ~brute)
            dist = np.linalg.norm((extra[:, ::-1] + 0.5) * RES - pos, axis=1)
            assert (dist <= SEEN_RANGE + RES * math.sqrt(2)).all()
        # the rays also count cells they touch at the range's and the view's edges and beside walls,
        # whose centres the exact sight misses: a few percent more, more where little is in view
        assert 1.0 <= min(ratios) and max(ratios) <= 1.2 and float(np.mean(ratios)) <= 1.1, ratios
    finally:
        env.close()


def test_rooms_entered_on_an_oracle_walk_through_doors():
    env = gym.make("CRL-PointNav-v0", split="val", image_size=32)
    try:
        base = env.unwrapped
        for k in range(6):
            env.reset(options={"episode_index": k})
            house = base.houses[0]
            rooms = {house.room_at(base.agent_pos[0].tolist())}
            done = False
            while not done:
                _, _, term, trunc, info = env.step(int(base.oracle_action()[0]))
                rooms.add(house.room_at(base.agent_pos[0].tolist()))
                done = bool(term[0] or trunc[0])
            rooms.discard(-1)
            assert info["rooms_entered"][0] == len(rooms), (k, rooms)
            assert float(info["rooms_share"][0]) == pytest.approx(len(rooms) / len(house.rooms), rel=1e-6)
            assert info["swept_cells_0p5m"][0] >= info["swept_cells_1m"][0] >= 1
    finally:
        env.close()


def test_skipping_what_a_step_cannot_change_counts_what_a_full_update_counts():
    """Blocked moves and looks up or down skip the update, turns skip the path: along a random walk
    of a real env (every action but STOP), the masks and metrics equal those of a twin Coverage
    that counts every step in full."""
    from crl_bench.envs.coverage import STATE_KEYS

    env = gym.make("CRL-ObjectNav-v0", split="val", num_envs=1, image_size=16)
    u = env.unwrapped
    env.reset(seed=1)
    twin = Coverage(u.coverage.maps, u.agent_cfg.hfov)
    twin.update(u.agent_pos, u.agent_pos, u.agent_heading)
    rng = np.random.default_rng(0)
    skipped = 0
    for _ in range(120):
        prev, head = u.agent_pos.clone(), u.agent_heading.clone()
        env.step(int(rng.integers(1, 6)))  # no STOP: the episode goes on
        skipped += bool(torch.equal(prev, u.agent_pos) and torch.equal(head, u.agent_heading))
        twin.invalidate()  # forget the last pose: count this step in full
        twin.update(prev, u.agent_pos, u.agent_heading)
        for k in STATE_KEYS:
            assert torch.equal(getattr(twin, k), getattr(u.coverage, k)), k
        for k, v in twin.metrics().items():
            assert torch.equal(v, u.coverage.metrics()[k]), k
    assert skipped > 5  # some steps changed no pose (blocked, or looking up or down)
    env.close()
