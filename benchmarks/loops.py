"""The loops ``env_speed.py`` times: a raw SAPIEN render loop and a crl-bench env on the same house.

Both render with the same camera shader pack (``--shader``, :mod:`crl_bench.scenes.shading`) and,
in one process, the same views (the raw loop replays the camera poses the env's last run took,
:meth:`RawLoop.replay`), so a ratio between them measures the env's own cost, not a difference in
what is drawn. Alone (a worker process of its own) the raw loop follows its own random walk.
"""

from __future__ import annotations

import math
import time

from crl_bench.registry import task_id
from crl_bench.scenes.shading import DEFAULT_SHADER

RANDOM_ACTIONS = (1, 2, 3)  # MOVE_FORWARD, TURN_LEFT, TURN_RIGHT
AGENT_RADIUS = 0.18  # NavEnv.AGENT_RADIUS: the grid the agent walks on
NEAR, FAR = 0.05, 30.0  # NavEnv's camera clipping planes


# ---------------------------------------------------------------------------------------------- raw loop
def random_walk(grid, n: int, seed: int, forward: float = 0.25, turn_deg: float = 30.0,
                samples: int = 5) -> list[tuple[float, float, float]]:
    """``n`` poses (x, y, heading) of a random walk with the env's actions and collision rule.

    Starts on a random navigable cell; each step is MOVE_FORWARD (taken only if every one of
    ``samples`` points along it is navigable, as in ``NavEnv._segment_free``), TURN_LEFT or TURN_RIGHT.
    """
    import numpy as np

    rng = np.random.default_rng(seed)
    cells = np.argwhere(grid.nav)
    x, y = (float(v) for v in grid.to_world(cells[rng.integers(len(cells))]))
    heading = float(rng.uniform(-math.pi, math.pi))
    h, w = grid.nav.shape
    res, (ox, oy) = grid.resolution, grid.origin

    def free(px: float, py: float) -> bool:
        ix, iy = math.floor((px - ox) / res), math.floor((py - oy) / res)
        return 0 <= ix < w and 0 <= iy < h and bool(grid.nav[iy, ix])

    poses = []
    turn = math.radians(turn_deg)
    for a in rng.choice(RANDOM_ACTIONS, size=n):
        if a == 1:
            tx, ty = x + forward * math.cos(heading), y + forward * math.sin(heading)
            if all(free(x + t * (tx - x), y + t * (ty - y)) for t in np.linspace(0, 1, samples + 1)[1:]):
                x, y = tx, ty
        else:
            heading = math.remainder(heading + (turn if a == 2 else -turn), 2 * math.pi)
        poses.append((x, y, heading))
    return poses


def render_device():
    """The SAPIEN render device a crl-bench env renders on (``NavEnv``'s default ``render_backend``).

    SAPIEN 3.0 renders on one device per process, so the raw scene must use the env's device to
    share a process with an env (a bare ``sapien.Scene()`` picks its own default device).
    """
    import torch
    from mani_skill.envs.utils.system.backend import parse_sim_and_render_backend

    return parse_sim_and_render_backend("physx_cpu", "gpu" if torch.cuda.is_available() else "cpu").render_device


class RawLoop:
    """A plain SAPIEN scene with the house and one agent camera; :meth:`run` renders frames."""

    def __init__(self, split: str, index: int, size: int, n_poses: int, seed: int = 0,
                 shader: str = DEFAULT_SHADER):
        import numpy as np
        import sapien

        from crl_bench.embodiment import AgentConfig
        from crl_bench.envs.nav_base import NavEnv
        from crl_bench.scenes.build import add_house_to_sapien_scene
        from crl_bench.scenes.house import generate_house
        from crl_bench.scenes.shading import draws_atlas, use_shader

        t0 = time.perf_counter()
        agent = AgentConfig()
        self.height = agent.camera_height
        house = generate_house(split, index, NavEnv.HOUSE_CONFIG)
        self.shader_pack = shader
        use_shader(shader)  # what the env's camera renders with
        self.scene = sapien.Scene([sapien.physx.PhysxCpuSystem(), sapien.render.RenderSystem(render_device())])
        add_house_to_sapien_scene(self.scene, house, atlas=draws_atlas(shader))  # as the env draws it
        hfov = math.radians(agent.hfov)
        fovy = 2 * math.atan(math.tan(hfov / 2) * size / size)  # square image: fovy == hfov
        self.camera = self.scene.add_camera("bench", size, size, fovy, NEAR, FAR)
        self.poses = [sapien.Pose([x, y, self.height], [math.cos(h / 2), 0.0, 0.0, math.sin(h / 2)])
                      for x, y, h in random_walk(house.grid(AGENT_RADIUS), n_poses, seed, agent.forward_step,
                                                 agent.turn_angle, agent.collision_samples)]
        self.setup_s = time.perf_counter() - t0
        self.i = 0
        self.last = np.zeros((size, size, 3), np.uint8)

    def frame(self):
        """One frame at the next pose of the walk: (H, W, 3) uint8."""
        import numpy as np

        self.camera.entity.set_pose(self.poses[self.i % len(self.poses)])
        self.i += 1
        self.scene.update_render()
        self.camera.take_picture()
        img = self.camera.get_picture("Color")
        if img.dtype != np.uint8:  # float shader packs: [0, 1] RGBA
            img = (np.clip(img, 0.0, 1.0) * 255).astype(np.uint8)
        self.last = np.ascontiguousarray(img[..., :3])
        return self.last

    def replay(self, raw_poses) -> None:
        """Follow these camera poses next (``(1, 7)`` or ``(7,)`` position + wxyz quaternion each, as
        :attr:`EnvLoop.poses` records them), so both loops render the same views."""
        import sapien

        self.poses = [sapien.Pose([float(v) for v in p.reshape(-1)[:3]], [float(v) for v in p.reshape(-1)[3:]])
                      for p in raw_poses]
        self.i = 0

    def run(self, n: int) -> float:
        """Render ``n`` frames; seconds taken."""
        t0 = time.perf_counter()
        for _ in range(n):
            self.frame()
        return time.perf_counter() - t0

    def close(self) -> None:
        self.camera = None
        self.scene = None


# ---------------------------------------------------------------------------------------------- env loop
class EnvLoop:
    """A crl-bench env on one house; :meth:`run` takes random steps (resets excluded from the time)."""

    def __init__(self, task: str, split: str, index: int, size: int, seed: int = 0, shader: str = DEFAULT_SHADER):
        import gymnasium as gym
        import numpy as np

        import crl_bench.tasks  # noqa: F401  (registers the tasks)

        t0 = time.perf_counter()
        self.env = gym.make(task_id(task), split=split, house_indices=[index], image_size=size, shader=shader)
        t1 = time.perf_counter()
        obs, _ = self.env.reset(seed=seed)
        self.make_s, self.reset_s = t1 - t0, time.perf_counter() - t1
        self.rgb_shape = tuple(self._rgb(obs).shape)
        self.rng = np.random.default_rng(seed)
        self.seed = seed
        self.resets = 0
        self.last = None
        self.poses: list = []  # the camera pose after each step of the last run (for RawLoop.replay)

    @staticmethod
    def _rgb(obs):
        import numpy as np
        import torch

        rgb = obs["rgb"]
        return rgb.cpu().numpy() if torch.is_tensor(rgb) else np.asarray(rgb)

    def run(self, n: int) -> float:
        """Take ``n`` steps; seconds taken, not counting resets at episode ends."""
        actions = self.rng.choice(RANDOM_ACTIONS, size=n)
        reset_time = 0.0
        base = self.env.unwrapped
        renders0 = getattr(base, "render_count", 0)
        self.poses = poses = []
        t0 = time.perf_counter()
        for a in actions:
            obs, _, terminated, truncated, _ = self.env.step(int(a))
            self.last = self._rgb(obs)
            poses.append(base._camera_raw_pose)  # a fresh tensor each step: no copy needed
            if bool(terminated) or bool(truncated):
                tr = time.perf_counter()
                self.resets += 1
                renders0 += 1  # the reset's frame is not a step's
                self.env.reset(seed=self.seed + self.resets)
                reset_time += time.perf_counter() - tr
        seconds = time.perf_counter() - t0 - reset_time
        # steps whose camera did not move (a blocked MOVE_FORWARD) reuse the last frame: count renders
        self.rendered_fraction = (getattr(base, "render_count", 0) - renders0) / max(1, n)
        return seconds

    def close(self) -> None:
        self.env.close()
