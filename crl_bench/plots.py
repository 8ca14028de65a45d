"""Curves from run directories: the paper's exploration figures (tiles explored per episode and
the contrastive loss of the collected data over pretraining, Figures 3 and 4), one line per run,
with the coverage that measures exploration beside the paper's tiles (:mod:`crl_bench.envs.coverage`)."""

from __future__ import annotations

import csv
import json
from pathlib import Path

from crl_bench.bootstrap import mean_se
from crl_bench.figures import plt, save_figure
from crl_bench.profiles import run_label

OLD_COLUMNS = {"episode_tiles_visited": "episode_endpoint_tiles"}
"""Columns of older ``metrics.csv`` files under their current names (the same numbers)."""
def read_metrics(run_dir: Path) -> tuple[str, list[dict]]:
    """(label, rows) of a run directory's ``metrics.csv`` (label: :func:`run_label` of its config.json;
    older column names read as today's, :data:`OLD_COLUMNS`)."""
    run_dir = Path(run_dir)
    path = run_dir / "metrics.csv"
    if not path.exists():
        raise FileNotFoundError(f"{path} not found: is {run_dir} a crl-bench run directory?")
    label = run_dir.name
    cfg = run_dir / "config.json"
    if cfg.exists():
        label = run_label(json.loads(cfg.read_text()))
    rows = list(csv.DictReader(open(path)))
    for r in rows:
        for old, new in OLD_COLUMNS.items():
            if old in r and new not in r:
                r[new] = r.pop(old)
    return label, rows


def _series(rows: list[dict], key: str) -> tuple[list[float], list[float]]:
    xs, ys = [], []
    for r in rows:
        v = r.get(key, "")
        if v not in ("", None) and v == v:
            xs.append(float(r["frames"]))
            ys.append(float(v))
    return xs, ys


def plot_exploration(run_dirs: list[Path], out: Path,
                     keys=(("episode_endpoint_tiles", "tiles explored per episode (the authors' end points)"),
                           ("episode_swept_cells_1m", "1 m floor cells swept per episode"),
                           ("episode_seen_share", "share of the house's floor seen per episode"),
                           ("contrastive_loss", "contrastive loss of collected data"))) -> Path:
    """One PNG with a panel per metric and a line per run."""
    runs = [read_metrics(d) for d in run_dirs]
    fig, axes = plt.subplots(1, len(keys), figsize=(5 * len(keys), 3.6), dpi=110)
    for ax, (key, title) in zip(axes, keys):
        for label, rows in runs:
            xs, ys = _series(rows, key)
            if xs:
                ax.plot(xs, ys, label=label, lw=1.3)
        ax.set_title(title, fontsize=9)
        ax.set_xlabel("frames")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    return save_figure(fig, out)


def _by_method(run_dirs: list[Path]) -> dict[str, list[list[dict]]]:
    groups: dict[str, list[list[dict]]] = {}
    for d in run_dirs:
        label, rows = read_metrics(d)
        groups.setdefault(label, []).append(rows)
    return groups


def _seed_curves(runs: list[list[dict]], key: str, bins: int = 40) -> tuple[list[float], list[float], list[float]]:
    """Per-seed curves binned on frames (each bin: the mean of the seed's logged values in it),
    then mean and standard error over the seeds that logged the bin."""
    top = max(float(r["frames"]) for rows in runs for r in rows)
    edges = [top * k / bins for k in range(bins + 1)]
    xs, means, ses = [], [], []
    for b in range(bins):
        vals = []
        for rows in runs:
            xv = [y for x, y in zip(*_series(rows, key)) if edges[b] < x <= edges[b + 1]]
            if xv:
                vals.append(sum(xv) / len(xv))
        if vals:
            stats = mean_se(vals)
            xs.append((edges[b] + edges[b + 1]) / 2)
            means.append(stats["mean"])
            ses.append(0.0 if stats["n"] < 2 else stats["se"])
    return xs, means, ses


DIAGNOSTIC_PANELS = (
    ("episode_endpoint_tiles", "tiles explored per episode (the authors' end points)"),
    ("episode_swept_cells_1m", "1 m floor cells swept per episode"),
    ("episode_seen_share", "share of the house's floor seen per episode"),
    ("contrastive_loss", "contrastive loss of collected data"),
    (("crl_reward_rollout", "crl_reward_heldout"), "CRL reward: rollout (solid) vs held-out (dashed)"),
    (("crl_reward_aug_std", "crl_reward_frame_std"), "reward std: augmentations (solid) vs frames (dashed)"),
    ("same_frame", "share of steps with an unchanged frame"),
    ("blocked_forward", "share of forward moves blocked"),
    ("pitch_at_limit", "share of steps at the pitch limit"),
    ("act_MOVE_FORWARD", "share of MOVE_FORWARD"),
    ("pixel_diversity", "pixel diversity of the rollout"),
)
"""The panels of :func:`plot_diagnostics`: a metrics column, or (solid, dashed) columns, and a title."""


def plot_diagnostics(run_dirs: list[Path], out: Path, panels=DIAGNOSTIC_PANELS) -> Path:
    """One PNG of the pretraining diagnostics (:mod:`crl_bench.diagnostics`): a line per method,
    the mean over its runs (seeds) with a band of one standard error."""
    groups = _by_method(run_dirs)
    cols = 3
    rows_n = -(-len(panels) // cols)
    fig, axes = plt.subplots(rows_n, cols, figsize=(4.6 * cols, 3.2 * rows_n), dpi=100, squeeze=False)
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for ax, (keys, title) in zip(axes.flat, panels):
        keys = (keys,) if isinstance(keys, str) else keys
        for c, (label, runs) in enumerate(groups.items()):
            for k, style in zip(keys, ("-", "--")):
                xs, m, se = _seed_curves(runs, k)
                if not xs:
                    continue
                colour = colours[c % len(colours)]
                ax.plot(xs, m, style, color=colour, lw=1.3, label=f"{label} (n={len(runs)})" if style == "-" else None)
                ax.fill_between(xs, [a - b for a, b in zip(m, se)], [a + b for a, b in zip(m, se)],
                                color=colour, alpha=0.2, lw=0)
        ax.set_title(title, fontsize=9)
        ax.set_xlabel("frames", fontsize=8)
        ax.grid(alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=7)
    for ax in list(axes.flat)[len(panels):]:
        ax.axis("off")
    return save_figure(fig, out)


SUMMARY_KEYS = ("episode_endpoint_tiles", "episode_length", "tiles_per_250_steps", "forward_moves_per_episode",
                "tiles_per_forward_move", "episode_swept_cells_1m", "episode_swept_cells_0p5m",
                "episode_swept_share_1m", "episode_seen_area", "episode_seen_share", "episode_rooms_share",
                "episode_categories_seen", "contrastive_loss",
                "crl_reward_rollout", "crl_reward_heldout", "crl_reward_aug_std", "crl_reward_frame_std", "same_frame",
                "blocked_forward", "pitch_at_limit", "act_STOP", "act_MOVE_FORWARD", "pixel_diversity")
"""Columns :func:`exploration_summary` reports: the coverage of finished episodes
(:mod:`crl_bench.envs.coverage`), losses and diagnostics. ``tiles_per_250_steps`` is derived, per run: the
window's mean tiles per episode over its mean episode length, x 250 (an exploration episode), so
an agent whose episodes end early (pointnav's STOP) compares with the explorers per step.
``forward_moves_per_episode`` is the window's mean share of steps that were unblocked forward
moves (per update: MOVE_FORWARD share x (1 - blocked share)) x its mean episode length;
``tiles_per_forward_move`` is the tiles per episode over those moves. Together they split a tile
gap into "moved less" and "fewer new tiles per move" (more moves onto floor already covered)."""


def _with_moved_share(row: dict) -> dict:
    """``row`` with ``moved_share``: the update's share of steps that were unblocked forward moves
    (taken per update, not from window means: the two shares move together over training)."""
    forward, blocked = row.get("act_MOVE_FORWARD", ""), row.get("blocked_forward", "")
    if forward in ("", None):
        return row
    if float(forward) == 0:
        return {**row, "moved_share": 0.0}
    if blocked in ("", None) or float(blocked) != float(blocked):
        return row
    return {**row, "moved_share": float(forward) * (1 - float(blocked))}


def exploration_summary(run_dirs: list[Path], last_fraction: float = 0.2) -> tuple[str, dict]:
    """Per method, each :data:`SUMMARY_KEYS` column averaged over the last ``last_fraction`` of
    training (the updates past ``(1 - last_fraction) * frames``), then mean (standard error) over
    the method's runs (seeds). Returns (a Markdown table, the numbers as a dict)."""
    out: dict[str, dict] = {}
    for label, runs in _by_method(run_dirs).items():
        per_key: dict[str, list[float]] = {}
        for rows in runs:
            top = max(float(r["frames"]) for r in rows)
            rows = [_with_moved_share(r) for r in rows]
            run: dict[str, float] = {}
            for k in (*SUMMARY_KEYS, "moved_share"):
                xs, ys = _series(rows, k)
                tail = [y for x, y in zip(xs, ys) if x > (1 - last_fraction) * top]
                if tail:
                    run[k] = sum(tail) / len(tail)
            if run.get("episode_length") and "episode_endpoint_tiles" in run:
                run["tiles_per_250_steps"] = 250 * run["episode_endpoint_tiles"] / run["episode_length"]
            moved = run.pop("moved_share", None)
            if moved is not None and "episode_length" in run:
                run["forward_moves_per_episode"] = moved * run["episode_length"]
                if moved > 0 and "episode_endpoint_tiles" in run:
                    run["tiles_per_forward_move"] = run["episode_endpoint_tiles"] / run["forward_moves_per_episode"]
            for k, v in run.items():
                per_key.setdefault(k, []).append(v)
        stats = {k: mean_se(v) for k, v in per_key.items()}
        for st in stats.values():  # one run: no standard error (None in the JSON, "–" in the table)
            st["se"] = st["se"] if st["n"] > 1 else None
        out[label] = {"runs": len(runs), **stats}
    keys = [k for k in SUMMARY_KEYS if any(k in v for v in out.values())]
    lines = ["| method | runs | " + " | ".join(keys) + " |", "|---|---:|" + "---:|" * len(keys)]
    for label, v in out.items():
        cells = [f"{v[k]['mean']:.3f} ({'–' if v[k]['se'] is None else format(v[k]['se'], '.3f')})" if k in v
                 else "–" for k in keys]
        lines.append(f"| {label} | {v['runs']} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n", out
