"""The house scene and the agent's camera of a navigation env (a mixin of :class:`NavEnv`).

Builds the houses of the envs (one per sub-scene), a kinematic actor without shapes that carries
the RGB camera, and renders it with a cache: the scenes are static, so a camera that did not move
(STOP, a blocked step) returns its last frame. On the CPU the render is pipelined: as soon as the
camera moves, its picture is submitted (:meth:`HouseCameraMixin.submit_render`; SAPIEN's
``take_picture`` returns at once and lavapipe rasterises in its own threads), the rest of the step
(coverage, metrics, the task's Python) runs meanwhile, and the observation collects the picture
(``get_picture`` waits for what is left). The pictures are the same; only the order changes.
``render()`` in ``rgb_array`` mode returns the video frame of :mod:`crl_bench.envs.render` (agent
view beside the map), not a ManiSkill render camera.
"""

from __future__ import annotations

import time

import numpy as np
import sapien
import torch
from mani_skill.sensors.camera import CameraConfig
from mani_skill.utils.structs.pose import Pose

from crl_bench.envs import render as video
from crl_bench.scenes.build import build_house_actor
from crl_bench.scenes.house import generate_house
from crl_bench.scenes.shading import draws_atlas, shader_config, use_shader


class HouseCameraMixin:
    """Scene building and camera rendering of :class:`crl_bench.envs.nav_base.NavEnv`."""

    def _build_houses(self, houses: list[int]) -> None:
        """Build the houses (indices within the scene split) of the envs and the camera mount."""
        self._render_cache = None  # a new scene: the last frame no longer applies
        self._submitted_pose = None
        self.loaded_houses = list(houses)
        self.houses = [generate_house(self.scene_split, h, self.HOUSE_CONFIG) for h in houses]
        for i, house in enumerate(self.houses):
            build_house_actor(self.scene, house, i if self.num_envs > 1 else None, name=f"house-{i}",
                              atlas=draws_atlas(self.shader))
        mount = self.scene.create_actor_builder()
        mount.initial_pose = sapien.Pose()
        self.camera_mount = mount.build_kinematic("camera_mount")

    def _load_lighting(self, options: dict):
        self.scene.set_ambient_light(list(self.houses[0].ambient))

    @property
    def _default_sensor_configs(self):
        s = self.image_size
        return [CameraConfig("rgb", pose=sapien.Pose(), width=s, height=s, fov=np.deg2rad(self.agent_cfg.hfov),
                             near=0.05, far=30.0, mount=self.camera_mount, shader_config=shader_config(self.shader))]

    def _setup_sensors(self, options: dict):
        use_shader(self.shader)  # SAPIEN's shader settings are global: set them right before the camera is made
        super()._setup_sensors(options)

    @property
    def _default_human_render_camera_configs(self):
        return []  # render() draws the agent's view beside the map instead (render_rgb_array)

    def camera_pose(self, pos: torch.Tensor, heading: torch.Tensor, pitch: torch.Tensor) -> Pose:
        """Batched camera pose (SAPIEN camera frame: x forward, y left, z up)."""
        cz, sz = torch.cos(heading / 2), torch.sin(heading / 2)
        cy, sy = torch.cos(-pitch / 2), torch.sin(-pitch / 2)
        q = torch.stack([cz * cy, -sz * sy, cz * sy, sz * cy], dim=-1)
        p = torch.cat([pos, torch.full_like(pos[:, :1], self.agent_cfg.camera_height)], dim=-1)
        return Pose.create_from_pq(p=p, q=q)

    def _update_camera(self, pose: Pose | None = None) -> None:
        pose = pose if pose is not None else self.camera_pose(self.agent_pos, self.agent_heading, self.agent_pitch)
        self.camera_mount.set_pose(pose)
        self._camera_raw_pose = pose.raw_pose.clone()
        if self.gpu_sim_enabled:
            self.scene._gpu_apply_all()

    # ------------------------------------------------------------------ obs / info / reward
    def _cached(self, pose: torch.Tensor | None) -> bool:
        cache = getattr(self, "_render_cache", None)
        return pose is not None and cache is not None and cache[0].shape == pose.shape and torch.equal(cache[0], pose)

    def submit_render(self) -> None:
        """Start rendering the camera's current view, unless the last frame already shows it (CPU
        simulation; the GPU path renders in :meth:`render_rgb`). The next :meth:`render_rgb`
        collects this picture (ManiSkill's ``Camera.get_obs``) instead of taking another."""
        pose = getattr(self, "_camera_raw_pose", None)
        if self.gpu_sim_enabled or pose is None or self._cached(pose):
            return
        t = time.perf_counter()
        self.scene.update_render(update_sensors=True, update_human_render_cameras=False)
        self.capture_sensor_data()  # ManiSkill's: take_picture of each sensor, which returns at once
        self._submitted_pose = pose.clone()
        self.render_seconds += time.perf_counter() - t

    def render_rgb(self) -> torch.Tensor:
        """Render the agent camera of every env: (N, H, W, 3) uint8 (``render_seconds``, ``render_count``).

        The scenes are static, so when no camera moved since the last render (STOP, a forward
        step blocked by a wall) the last frame is returned again instead of rendering it anew.
        """
        pose = getattr(self, "_camera_raw_pose", None)
        if self._cached(pose):
            return self._render_cache[1].clone()
        t = time.perf_counter()
        submitted, self._submitted_pose = getattr(self, "_submitted_pose", None), None
        if submitted is not None and torch.equal(submitted, pose):  # taken in submit_render: collect it
            rgb = self.scene.sensors["rgb"].get_obs(rgb=True, depth=False, position=False, segmentation=False)["rgb"]
        else:
            rgb = self._get_obs_sensor_data()["rgb"]["rgb"]
        self.render_seconds += time.perf_counter() - t
        self.render_count += 1
        self._render_cache = (pose.clone(), rgb.clone()) if pose is not None else None
        return rgb

    def render_all(self):
        """``render_mode="all"`` (ManiSkill's): the ``rgb_array`` frame and the ``sensors`` view side by side."""
        from mani_skill.utils.visualization.misc import tile_images

        return tile_images([self.render_rgb_array().cpu(), self.render_sensors().cpu()])

    def render_rgb_array(self, camera_name: str | None = None):
        """``render_mode="rgb_array"``: (N, H, W, 3) uint8, the agent's view beside the top-down map
        with the path so far, the goal and the metrics (:func:`crl_bench.envs.render.video_frame`)."""
        return video.video_frames(self)
