"""Each encoder's row minus the others' in a study's kept cells: per task, learner and split, the
difference of the mean SPL (or ``--metric``) of two methods with their combined standard error
(sqrt(se_a^2 + se_b^2): the seeds of two rows are independent runs, so unpaired; the project's
:func:`crl_bench.harness.il_tables._unpaired_gap`, as for the blind gap) and the difference in units
of it. Rows with one seed are left out (no standard error); the gaps to the shuffled-instruction
evaluations (paired by seed) are in ``il_results.md`` itself.

Usage: python baselines/instruction_small/differences.py CELLS_DIR [--metric spl] [--out FILE.md]
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

from cell_times import emit, finished_cells  # this folder's script, beside this one

from crl_bench.harness.il_tables import _unpaired_gap
from crl_bench.harness.imitation import NO_LEARNER

ORDER = ["crl", "random", "atc", "rnd", "scratch", "imagenet", "random-init", "blind", "random-agent"]
"""Row order: Table 2's encoders, then the controls; other methods follow, by name."""


def differences(cells: list[dict], metric: str = "spl") -> list[dict]:
    """One record per (task, learner, split, method a, method b) with a before b in :data:`ORDER`."""
    rows: dict[tuple[str, str, str], dict[str, list[dict]]] = {}
    learners = {(c["task"], c["learner"]) for c in cells if c["learner"] != NO_LEARNER}
    for c in cells:
        # the random agent has no learner: compare it with every learner's rows of its task
        mine = [lr for t, lr in learners if t == c["task"]] if c["learner"] == NO_LEARNER else [c["learner"]]
        for lr in mine:
            for split, m in c["splits"].items():
                rows.setdefault((c["task"], lr, split), {}).setdefault(c["method"], []).append(m)
    rank = {m: i for i, m in enumerate(ORDER)}
    out = []
    for (task, learner, split), by_method in sorted(rows.items()):
        methods = sorted((m for m, seeds in by_method.items() if len(seeds) > 1),
                         key=lambda m: (rank.get(m, len(ORDER)), m))
        for i, a in enumerate(methods):
            for b in methods[i + 1:]:
                gap = _unpaired_gap(by_method[a], by_method[b], (metric,)).get(metric)
                if gap is None:
                    continue
                diff, se = gap["mean"], gap["se"]
                in_se = diff / se if se > 0 else (math.copysign(math.inf, diff) if diff else 0.0)
                out.append({"task": task, "learner": learner, "split": split, "a": a, "b": b,
                            "diff": diff, "se": se, "in_se": in_se})
    return out


def markdown_lines(records: list[dict], metric: str) -> list[str]:
    """A table of :func:`differences`' records."""
    lines = [f"{metric}: row a minus row b, mean over seeds (combined standard error; difference / SE)", "",
             "| task | learner | split | a | b | a - b | SE | a - b in SE |", "|---|---|---|---|---|---:|---:|---:|"]
    for r in records:
        lines.append(f"| {r['task']} | {r['learner']} | {r['split']} | {r['a']} | {r['b']} | {r['diff']:+.3f} "
                     f"| {r['se']:.3f} | {r['in_se']:+.1f} |")
    return lines


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("cells", type=Path)
    p.add_argument("--metric", default="spl")
    p.add_argument("--out", type=Path, default=None)
    args = p.parse_args()
    cells = [cell for _, cell in finished_cells(args.cells)]
    emit(markdown_lines(differences(cells, args.metric), args.metric), args.out)


if __name__ == "__main__":
    main()
