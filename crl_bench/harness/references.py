"""Reference rows beside a user's downstream table: the committed ``small`` cells of
``baselines/downstream_small/`` (a random encoder, scratch, the uniform random agent), marked as
references with their code version and whether their settings are this run's, and one line on what
the table can and cannot show at this scale.

Found beside the package in a clone (an installed wheel has no ``baselines/``: no reference rows).
"""

from __future__ import annotations

from pathlib import Path

from crl_bench.config_flags import differences
from crl_bench.files import load_json

REFERENCE_DIR = Path(__file__).resolve().parents[2] / "baselines" / "downstream_small"
"""The committed ``small`` Table 1 (its README says how it was made)."""
REFERENCE_METHODS = ("random", "scratch")
"""The reference encoders' rows (crl's is the user's own)."""
NOT_SETTINGS = ("method", "seed", "wandb", "device", "backend", "checkpoint_every", "worker_restarts",
                "worker_timeout_s", "freeze_encoder")
"""Config fields that do not change a cell's numbers (or name the row)."""
WHAT_IT_SHOWS = ("At the small profile ObjectNav and ImageNav RL separate no encoder: every row, the references "
                 "included, scores success 0 and SoftSPL within a few SE of the random agent (the paper's own "
                 "ObjectNav success is 0.003-0.040 at 10M frames). What does separate encoders here: the "
                 "probes (crl-bench run --method crl --task probe, minutes) and imitation on InstructionNav "
                 "(crl-bench run --method crl --task instruction --learner bc).")
"""The line printed under a ``small`` RL table of ObjectNav or ImageNav."""


def _differences(reference: dict, cfg) -> list[str]:
    """The settings in which a reference cell's ``config.json`` differs from ``cfg``."""
    return [k for k in differences(cfg, reference) if k not in NOT_SETTINGS]


def reference_table(tasks: list[str], configs: dict, root: Path = REFERENCE_DIR,
                    mine: list[dict] | None = None) -> str | None:
    """Markdown rows of the reference cells of ``tasks`` (``configs``: this run's downstream config of
    each task, to say whether the settings match), then the random agent on the same episodes, under
    the rows of this run's own cells ``mine`` (:func:`crl_bench.harness.tables.find_cells`), so the
    user's numbers stand beside the references; None when there are no committed references (not
    a clone, or other tasks)."""
    from crl_bench.harness.tables import COLUMN_NAMES, _fmt, metric_keys, table_rows

    if not (root / "cells").is_dir():
        return None
    meta = load_json(root / "reference.json", f"restore {root / 'reference.json'} from git")
    cells = [c for m in REFERENCE_METHODS for c in _cells(root / "cells" / m) if c["task"] in tasks]
    agent = [{"method": "random agent", "task": t, "seed": int(p.parent.name[4:]), **load_json(p, "")}
             for t in tasks for p in sorted((root / "random_agent" / t).glob("seed*/summary.json"))]
    if not cells and not agent:
        return None
    methods, found, aggs = table_rows(cells + agent)
    header = ["row", "settings"] + [f"{t} {COLUMN_NAMES[m]}" for t in found for m in metric_keys(t)]
    lines = [f"Your rows beside the reference rows ({root.relative_to(root.parents[1])}, code "
             f"{meta['code_version']}; {meta['note']}):", "", "| " + " | ".join(header) + " |",
             "|" + "---|" * len(header)]
    own = [c for c in mine or () if c["task"] in found]
    if own:
        my_methods, _, my_aggs = table_rows(own)
        for method in my_methods:
            lines.append("| " + " | ".join([f"{method} (this run)", "this run's"]
                                           + [_fmt(my_aggs.get((method, t)), m) for t in found for m in metric_keys(t)])
                         + " |")
    for method in methods:
        differ = sorted({d for c in cells if c["method"] == method
                         for d in _differences(load_json(Path(c["_dir"]) / "config.json", ""), configs[c["task"]])})
        settings = "no policy" if method == "random agent" else (
            "this run's" if not differ else "differ: " + ", ".join(differ))
        lines.append("| " + " | ".join([f"{method} (reference)", settings]
                                       + [_fmt(aggs.get((method, t)), m) for t in found for m in metric_keys(t)])
                     + " |")
    return "\n".join(lines)


def _cells(d: Path) -> list[dict]:
    from crl_bench.harness.tables import find_cells

    return find_cells([d]) if d.is_dir() else []
