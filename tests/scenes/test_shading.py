"""The camera shader packs: the fast ``lambert`` pack draws what ManiSkill's ``minimal`` pack draws."""

from __future__ import annotations

import math
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import sapien

import crl_bench  # noqa: F401  (registers the tasks)
from crl_bench.envs.nav_base import AgentConfig, NavEnv
from crl_bench.scenes.build import add_house_to_sapien_scene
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


def _pictures(shader_names, poses):
    """Render ``poses`` with one camera per shader pack in one raw SAPIEN scene of house val/0003."""
    from mani_skill.envs.utils.system.backend import parse_sim_and_render_backend

    device = parse_sim_and_render_backend("physx_cpu", "cpu").render_device
    scene = sapien.Scene([sapien.physx.PhysxCpuSystem(), sapien.render.RenderSystem(device)])
    house = generate_house("val", 3, NavEnv.HOUSE_CONFIG)
    add_house_to_sapien_scene(scene, house)
    cams = {}
    for name in shader_names:
        use_shader(name)
        cams[name] = scene.add_camera(name, SIZE, SIZE, math.radians(AgentConfig().hfov), 0.05, 30.0)
    out = {name: [] for name in shader_names}
    height = AgentConfig().camera_height
    for x, y, h in poses:
        for cam in cams.values():
            cam.entity.set_pose(sapien.Pose([x, y, height], [math.cos(h / 2), 0, 0, math.sin(h / 2)]))
        scene.update_render()
        for name, cam in cams.items():
            cam.take_picture()
            img = cam.get_picture("Color")
            assert img.dtype == np.uint8, (name, img.dtype)
            out[name].append(img[..., :3].astype(np.int16))
    return {k: np.stack(v) for k, v in out.items()}


def test_lambert_matches_minimal_pixels():
    house = generate_house("val", 3, NavEnv.HOUSE_CONFIG)
    grid = house.grid(NavEnv.AGENT_RADIUS)
    rng = np.random.default_rng(0)
    cells = np.argwhere(grid.nav)[rng.choice(int(grid.nav.sum()), 12, replace=False)]
    poses = [(*grid.to_world(c), float(rng.uniform(-math.pi, math.pi))) for c in cells]
    pics = _pictures(("minimal", "lambert"), poses)
    fast, ref = pics["lambert"], pics["minimal"]
    assert ref.std() > 10  # real pictures of a house, not a blank frame
    diff = np.abs(fast - ref)
    assert diff.mean() < 1.0, f"mean |lambert - minimal| = {diff.mean():.2f} levels"
    assert np.percentile(diff, 99.9) <= 6, f"99.9th percentile |diff| = {np.percentile(diff, 99.9)}"
    # per-frame differences are small too (no frame is lit differently)
    assert diff.reshape(len(poses), -1).mean(axis=1).max() < 2.0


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
