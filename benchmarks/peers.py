"""Peer simulators timed by ``env_speed.py`` side by side with ours: MiniWorld (Chevalier-Boisvert
et al.), the lightweight 3D navigation simulator, on ``MiniWorld-FourRooms-v0``.

MiniWorld renders with OpenGL through pyglet; here it runs headless (pyglet's EGL path, on
Mesa's llvmpipe on a CPU machine). ``pyglet.options["headless"]`` must be set before pyglet's GL
module is imported, so :class:`MiniWorldLoop` imports MiniWorld lazily.
"""

from __future__ import annotations

import time

MINIWORLD_TASK = "MiniWorld-FourRooms-v0"
MINIWORLD_ACTIONS = (0, 1, 2)  # turn_left, turn_right, move_forward: the same moves as our random loop


def miniworld_available() -> str | None:
    """None when MiniWorld can be imported headless; otherwise the reason it cannot."""
    try:
        import pyglet

        pyglet.options["headless"] = True
        import miniworld  # noqa: F401
    except Exception as e:  # noqa: BLE001 (ImportError, or no EGL display: reported, not raised)
        return f"{type(e).__name__}: {e}"
    return None


class MiniWorldLoop:
    """``MiniWorld-FourRooms-v0`` at ``size`` x ``size`` RGB; :meth:`run` takes random steps
    (resets at episode ends are not timed, as in ``env_speed.EnvLoop``)."""

    def __init__(self, size: int, seed: int = 0):
        import numpy as np
        import pyglet

        pyglet.options["headless"] = True
        import gymnasium as gym
        import miniworld  # noqa: F401  (registers the MiniWorld envs)

        t0 = time.perf_counter()
        self.env = gym.make(MINIWORLD_TASK, obs_width=size, obs_height=size)
        obs, _ = self.env.reset(seed=seed)
        self.setup_s = time.perf_counter() - t0
        self.rgb_shape = tuple(np.asarray(obs).shape)
        self.rng = np.random.default_rng(seed)
        self.seed = seed
        self.resets = 0
        self.last = np.asarray(obs)

    def run(self, n: int) -> float:
        """Take ``n`` steps; seconds taken, not counting resets."""
        import numpy as np

        actions = self.rng.choice(MINIWORLD_ACTIONS, size=n)
        reset_time = 0.0
        t0 = time.perf_counter()
        for a in actions:
            obs, _, terminated, truncated, _ = self.env.step(int(a))
            self.last = np.asarray(obs)
            if terminated or truncated:
                tr = time.perf_counter()
                self.resets += 1
                self.env.reset(seed=self.seed + self.resets)
                reset_time += time.perf_counter() - tr
        return time.perf_counter() - t0 - reset_time

    def close(self) -> None:
        self.env.close()
