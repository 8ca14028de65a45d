"""Curves from run directories: the paper's exploration figures (tiles explored per episode and
the contrastive loss of the collected data over pretraining, Figures 3 and 4), one line per run."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def save_figure(fig, out: Path) -> Path:
    """Lay out, write and close a matplotlib figure (parent folders created)."""
    fig.tight_layout()
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out)
    plt.close(fig)
    return out


def read_metrics(run_dir: Path) -> tuple[str, list[dict]]:
    """(label, rows) of a run directory's ``metrics.csv`` (label: the method from config.json)."""
    run_dir = Path(run_dir)
    path = run_dir / "metrics.csv"
    if not path.exists():
        raise FileNotFoundError(f"{path} not found: is {run_dir} a crl-bench run directory?")
    label = run_dir.name
    cfg = run_dir / "config.json"
    if cfg.exists():
        label = json.loads(cfg.read_text()).get("method", label)
    return label, list(csv.DictReader(open(path)))


def _series(rows: list[dict], key: str) -> tuple[list[float], list[float]]:
    xs, ys = [], []
    for r in rows:
        v = r.get(key, "")
        if v not in ("", None) and v == v:
            xs.append(float(r["frames"]))
            ys.append(float(v))
    return xs, ys


def plot_exploration(run_dirs: list[Path], out: Path,
                     keys=(("episode_tiles_visited", "tiles explored per episode"),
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
