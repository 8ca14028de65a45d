"""Top-down maps of houses: rooms by type, walls, furniture by category, an episode's path."""

from __future__ import annotations

import textwrap
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.patches import Rectangle  # noqa: E402

from crl_bench.figures import save_figure  # noqa: E402
from crl_bench.scenes.house import House, wall_rects  # noqa: E402
from crl_bench.scenes.raster import ROOM_COLORS  # noqa: E402


def draw_topdown(house: House, path: Path, episode=None, agent_radius: float = 0.18,
                 trajectory=None) -> Path:
    """Write a PNG map of ``house``; with an episode, its start, goal and reference path."""
    w, d = house.size
    fig, ax = plt.subplots(figsize=(max(4.0, w * 0.7), max(3.5, d * 0.7)), dpi=110)
    for room in house.rooms:
        x0, y0, x1, y1 = room.bounds
        ax.add_patch(Rectangle((x0, y0), x1 - x0, y1 - y0, color=ROOM_COLORS.get(room.type, "#ddd"), zorder=0))
        ax.text((x0 + x1) / 2, y1 - 0.25, room.type.replace("_", " "), ha="center", va="top", fontsize=7,
                color="#555", zorder=5)
    grid = house.grid(agent_radius)
    ax.imshow(grid.nav, origin="lower", extent=(0, grid.nav.shape[1] * grid.resolution, 0,
                                                 grid.nav.shape[0] * grid.resolution),
              cmap="Greys", alpha=0.12, zorder=1)
    for x0, y0, x1, y1 in wall_rects(house.rooms, house.doors, house.config):
        ax.add_patch(Rectangle((x0, y0), x1 - x0, y1 - y0, color="#333", zorder=3))
    for obj in house.objects:
        (x, y), (ex, ey) = obj.position, obj.half_extent
        ax.add_patch(Rectangle((x - ex, y - ey), 2 * ex, 2 * ey, facecolor="#b08a5a", edgecolor="#5a4020",
                               alpha=0.8, zorder=4))
        ax.text(x, y, obj.category, ha="center", va="center", fontsize=5, zorder=6)
    if episode is not None:
        pts = episode.reference_path
        if pts:
            ax.plot([p[0] for p in pts], [p[1] for p in pts], "-", color="#d62728", lw=1.5, zorder=7,
                    label="shortest path")
        sx, sy = episode.start_position
        ax.plot(sx, sy, "o", color="#1f77b4", ms=6, zorder=8, label="start")
        if "position" in episode.goal:
            gx, gy = episode.goal["position"]
            ax.plot(gx, gy, "*", color="#2ca02c", ms=11, zorder=8, label="goal")
        goal = {k: v for k, v in episode.goal.items() if k != "instruction"}
        title = f"{house.name}  {episode.episode_id}  goal={goal}  l={episode.start_geodesic_distance:.2f} m"
        if "instruction" in episode.goal:  # InstructionNav: the words under the facts, wrapped
            title = textwrap.fill(title, 110) + "\n" + textwrap.fill(episode.goal["instruction"], 110)
    else:
        title = house.name
    if trajectory is not None:
        ax.plot([p[0] for p in trajectory], [p[1] for p in trajectory], "-", color="#1f77b4", lw=1, zorder=7,
                label="agent")
    ax.set_title(title, fontsize=7)
    ax.set_xlim(-0.2, w + 0.2)
    ax.set_ylim(-0.2, d + 0.2)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    if episode is not None:
        ax.legend(loc="lower right", fontsize=6)
    return save_figure(fig, path)
