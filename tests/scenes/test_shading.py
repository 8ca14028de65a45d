"""The camera shader packs: the fast ``lambert`` pack draws what ManiSkill's ``minimal`` pack draws."""

from __future__ import annotations

import math
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import sapien
from tolerance import elementwise_atol

import crl_bench.tasks  # noqa: F401  (registers the tasks)
from crl_bench.embodiment import AgentConfig
from crl_bench.envs.nav_base import NavEnv
from crl_bench.scenes.build import (
    ATLAS_CELL,
    ATLAS_COLUMNS,
    ATLAS_PAD,
    ATLAS_UV_STRIDE,
    _atlas_image,
    add_house_to_sapien_scene,
    atlas_uvs,
)
from crl_bench.scenes.house import generate_house
from crl_bench.scenes.shading import DEFAULT_SHADER, SHADERS, check_shader, shader_dir, use_shader

SIZE = 64


def test_unknown_shader_is_named():
    with pytest.raises(ValueError, match="unknown shader 'pbr'.*lambert, minimal"):
        check_shader("pbr")
    with pytest.raises(ValueError, match="unknown shader"):
        gym.make("CRL-Explore-v0", image_size=32, shader="pbr")
    assert DEFAULT_SHADER in SHADERS


def test_shipped_pack_has_its_stages():
    path = shader_dir("lambert")
    assert path.endswith("lambert") and shader_dir("minimal") == "minimal"
    assert {p.name for p in Path(path).iterdir()} >= {"gbuffer.vert", "gbuffer.frag"}


def _pictures(variants, poses):
    """Render ``poses`` of house val/0003 once per (shader, atlas) variant, each in its own raw SAPIEN scene."""
    from mani_skill.envs.utils.system.backend import parse_sim_and_render_backend

    device = parse_sim_and_render_backend("physx_cpu", "cpu").render_device
    house = generate_house("val", 3, NavEnv.HOUSE_CONFIG)
    height, fov = AgentConfig().camera_height, math.radians(AgentConfig().hfov)
    out = {}
    for shader, atlas in variants:
        use_shader(shader)
        scene = sapien.Scene([sapien.physx.PhysxCpuSystem(), sapien.render.RenderSystem(device)])
        add_house_to_sapien_scene(scene, house, atlas=atlas)
        cam = scene.add_camera("c", SIZE, SIZE, fov, 0.05, 30.0)
        frames = []
        for x, y, h in poses:
            cam.entity.set_pose(sapien.Pose([x, y, height], [math.cos(h / 2), 0, 0, math.sin(h / 2)]))
            scene.update_render()
            cam.take_picture()
            img = cam.get_picture("Color")
            assert img.dtype == np.uint8, (shader, img.dtype)
            frames.append(img[..., :3].astype(np.int16))
        out[shader, atlas] = np.stack(frames)
    return out


@pytest.fixture(scope="module")
def pictures():
    house = generate_house("val", 3, NavEnv.HOUSE_CONFIG)
    grid = house.grid(NavEnv.AGENT_RADIUS)
    rng = np.random.default_rng(0)
    cells = np.argwhere(grid.nav)[rng.choice(int(grid.nav.sum()), 12, replace=False)]
    poses = [(*grid.to_world(c), float(rng.uniform(-math.pi, math.pi))) for c in cells]
    return _pictures((("minimal", False), ("lambert", False), ("lambert", True)), poses)


@pytest.mark.parametrize("atlas", [False, True], ids=["groups", "atlas"])
def test_lambert_matches_minimal_pixels(pictures, atlas):
    fast, ref = pictures["lambert", atlas], pictures["minimal", False]
    assert ref.std() > 10  # real pictures of a house, not a blank frame
    diff = np.abs(fast - ref)
    assert diff.mean() < 1.0, f"mean |lambert - minimal| = {diff.mean():.2f} levels"
    assert np.percentile(diff, 99.9) <= 6, f"99.9th percentile |diff| = {np.percentile(diff, 99.9)}"
    # per-frame differences are small too (no frame is lit differently)
    assert diff.reshape(len(diff), -1).mean(axis=1).max() < 2.0


def test_atlas_draws_what_the_groups_draw(pictures):
    diff = np.abs(pictures["lambert", True] - pictures["lambert", False])
    assert diff.mean() < 0.2 and np.percentile(diff, 99) <= 2, (diff.mean(), np.percentile(diff, 99))


def test_atlas_image_layout():
    rng = np.random.default_rng(0)
    imgs = [rng.integers(0, 256, (ATLAS_CELL, ATLAS_CELL, 4), dtype=np.uint8) for _ in range(ATLAS_COLUMNS + 1)]
    atlas = _atlas_image(imgs)
    stride = ATLAS_CELL + 2 * ATLAS_PAD
    assert atlas.shape == (2 * stride, ATLAS_COLUMNS * stride, 4)
    cell = atlas[stride:2 * stride, :stride]  # image 16: row 1, column 0
    np.testing.assert_array_equal(cell[ATLAS_PAD:-ATLAS_PAD, ATLAS_PAD:-ATLAS_PAD], imgs[-1])
    np.testing.assert_array_equal(cell[:ATLAS_PAD, ATLAS_PAD:-ATLAS_PAD], imgs[-1][-ATLAS_PAD:])  # wrapped
    with pytest.raises(ValueError, match="64x64 RGBA"):
        _atlas_image([np.zeros((32, 32, 4), np.uint8)])


def test_atlas_uvs_keep_the_repeat_and_name_the_cell():
    uvs = np.array([[-2.25, 3.5], [1.75, 5.0]], np.float32)
    out = atlas_uvs(uvs, ATLAS_COLUMNS + 2)  # row 1, column 2
    # whole repeats; float32 additions and a floor on values up to |out| (tests/tolerance.py)
    np.testing.assert_allclose(out - uvs, [[3 + 2 * ATLAS_UV_STRIDE, -3 + ATLAS_UV_STRIDE]] * 2, rtol=0,
                               atol=elementwise_atol(4, float(np.abs(out).max())))
    np.testing.assert_array_equal(np.floor(out / ATLAS_UV_STRIDE), [[2, 1], [2, 1]])
    with pytest.raises(ValueError, match="spans .* texture repeats"):
        atlas_uvs(np.array([[0.0, 0.0], [ATLAS_UV_STRIDE + 1, 0.0]], np.float32), 0)


def test_env_shader_option_renders_the_same_scene():
    obs = {}
    for name in ("lambert", "minimal"):
        env = gym.make("CRL-PointNav-v0", split="val", image_size=SIZE, shader=name)
        assert env.unwrapped.shader == name
        o, _ = env.reset(seed=3, options={"episode_index": 0})
        o, *_ = env.step(2)  # TURN_LEFT: a second, different frame
        obs[name] = o["rgb"].cpu().numpy().astype(np.int16)
        env.close()
    assert obs["lambert"].shape == (1, SIZE, SIZE, 3)
    assert np.abs(obs["lambert"] - obs["minimal"]).mean() < 1.0


def test_shader_and_builder_agree_on_the_atlas_layout():
    import re

    frag = (Path(shader_dir("lambert")) / "gbuffer.frag").read_text()
    consts = {k: float(v) for k, v in re.findall(r"const float (ATLAS_\w+) = ([0-9.]+);", frag)}
    assert consts == {"ATLAS_CELL": ATLAS_CELL, "ATLAS_PAD": ATLAS_PAD}
