"""Video frames of navigation envs, like habitat's evaluation videos: the agent's view beside the
top-down map with the goal, the path so far, the agent and the episode's metrics.

``render_mode="rgb_array"`` makes ``env.render()`` return these frames, so ManiSkill's
``RecordEpisode`` and gymnasium's video recorders write them.
"""

from __future__ import annotations

import numpy as np
import torch
from PIL import Image, ImageDraw

from crl_bench.scenes.raster import GOAL, PATH, house_map, to_pixel

MAP_SCALE = 1
"""Map pixels per grid cell (one cell: 5 cm)."""
TEXT_HEIGHT = 14
"""Pixels of the metrics line under the frame."""


def _goal_map(env, i: int) -> np.ndarray:
    """The house map of env ``i`` with its goal cells in green (cached per house and goal)."""
    house, ep = env.houses[i], env.current_episodes[i]
    base = house_map(house)
    if not env.HAS_GOAL or ep is None:
        return base
    key = ("raster_goal", repr(sorted(ep.goal.items())))
    if key not in house.cache:
        img = base.copy()
        cells = np.asarray(env.goal_cells(house, env.grids[i], ep.goal)).reshape(-1, 2)
        img[base.shape[0] - 1 - cells[:, 0], cells[:, 1]] = GOAL
        house.cache[key] = img
    return house.cache[key]


def _caption(env, info: dict, i: int) -> str:
    parts = [f"{env.TASK_NAME}", f"step {int(env.elapsed_steps[i]) if hasattr(env, 'elapsed_steps') else 0}"]
    for k in ("distance_to_goal", "success", "spl", "softspl", "ndtw"):
        if k in info:
            parts.append(f"{k} {float(info[k][i]):.2f}")
    if "endpoint_tiles" in info:
        parts.append(f"tiles {int(info['endpoint_tiles'][i])}  swept {int(info['swept_cells_1m'][i])} m2  "
                     f"seen {float(info['seen_area'][i]):.1f} m2 ({100 * float(info['seen_share'][i]):.0f}%)  "
                     f"rooms {int(info['rooms_entered'][i])}")
    return "  ".join(parts)


def video_frames(env, paths: list | None = None) -> torch.Tensor:
    """(N, H, W, 3) uint8: per env, its camera view (scaled to the map's height) beside its map with
    the path so far (``paths``: per env a list of (x, y); default the env's ``trajectories``)."""
    paths = env.trajectories if paths is None else paths
    views = env.render_rgb().cpu().numpy()
    info = env.evaluate()
    res = env.HOUSE_CONFIG.grid_resolution / MAP_SCALE
    frames = []
    for i in range(env.num_envs):
        m = _goal_map(env, i).repeat(MAP_SCALE, 0).repeat(MAP_SCALE, 1)
        size = max(m.shape[0], 128)
        view = Image.fromarray(views[i]).resize((size, size), Image.NEAREST)
        canvas = Image.new("RGB", (size + m.shape[1], size + TEXT_HEIGHT), (255, 255, 255))
        canvas.paste(view, (0, 0))
        canvas.paste(Image.fromarray(m), (size, 0))
        draw = ImageDraw.Draw(canvas)
        path = list(paths[i]) or [tuple(env.agent_pos[i].tolist())]
        px = to_pixel(np.asarray(path), m.shape[:2], res)
        if len(px) > 1:
            draw.line([(size + c, r) for r, c in px], fill=PATH, width=2)
        r, c = px[-1]
        h = float(env.agent_heading[i])
        draw.ellipse([size + c - 5, r - 5, size + c + 5, r + 5], fill=(214, 39, 40))
        draw.line([(size + c, r), (size + c + 10 * np.cos(h), r - 10 * np.sin(h))], fill=(0, 0, 0), width=2)
        draw.text((2, size + 1), _caption(env, info, i), fill=(0, 0, 0))
        frames.append(np.asarray(canvas))
    hmax = max(f.shape[0] for f in frames)
    wmax = max(f.shape[1] for f in frames)
    out = np.full((len(frames), hmax, wmax, 3), 255, dtype=np.uint8)
    for i, f in enumerate(frames):
        out[i, : f.shape[0], : f.shape[1]] = f
    return torch.from_numpy(out)


def write_video(frames: list[np.ndarray], path, fps: int = 10) -> None:
    """Write (H, W, 3) uint8 frames as an H.264 MP4 (imageio's ffmpeg), padded white to a multiple
    of 16 pixels (what the codec wants); the file appears atomically."""
    import os

    import imageio.v2 as imageio

    h = max(f.shape[0] for f in frames)
    w = max(f.shape[1] for f in frames)
    h, w = -(-h // 16) * 16, -(-w // 16) * 16
    tmp = f"{path}.tmp.mp4"
    with imageio.get_writer(tmp, fps=fps, macro_block_size=1, quality=7) as writer:
        for f in frames:
            canvas = np.full((h, w, 3), 255, dtype=np.uint8)
            canvas[: f.shape[0], : f.shape[1]] = f
            writer.append_data(canvas)
    os.replace(tmp, path)
