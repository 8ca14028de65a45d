"""Question (d) of the exploration study: each row's probe numbers against both random protocols'.

Reads the study's probe table (``probes/probe_results.json``, ``crl-bench probe``) and writes, for
every row and each probe's primary metric, its gap to the walker (``random``) and to the paper's
random agent (``random-stop``): mean over the row's encoders minus the reference's, the combined SE
(the two rows' SEs over their encoders, in quadrature), the gap in combined SEs, and 2 combined SE
as a share of the reference's mean (the smallest gap these seeds could detect).

Usage: python baselines/exploration_small/probe_answers.py [probes/probe_results.json] > probes/vs_random.md
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

PRIMARY = {"objects": "map", "room_type": "balanced_accuracy", "free_space": "balanced_accuracy",
           "same_place": "recall_at_1"}
EXTRA = {"room_type": "balanced_accuracy_objects_in_view"}
REFERENCES = ("random", "random-stop")


def main(path: Path) -> str:
    agg = json.loads(path.read_text())["aggregate"]
    cols = [(t, m) for t, m in PRIMARY.items()] + [(t, m) for t, m in EXTRA.items()]
    lines = [f"Probe rows against both random protocols ({path}); gap = row - reference, mean over encoders; "
             "SE combined in quadrature; z = gap / combined SE; '2 SE / ref' the smallest detectable gap as a share "
             "of the reference's mean.", ""]
    for ref in REFERENCES:
        if ref not in agg:
            continue
        lines += [f"## vs {ref}", "", "| row | encoders | " + " | ".join(f"{t} {m}: gap (SE), z, 2 SE / ref"
                                                                        for t, m in cols) + " |",
                  "|---|---:|" + "---:|" * len(cols)]
        for row, stats in agg.items():
            if row == ref:
                continue
            cells = []
            for t, m in cols:
                a, b = stats[t][m], agg[ref][t][m]
                se = math.sqrt(sum(x["se"] ** 2 for x in (a, b) if x["se"] == x["se"]))
                gap = a["mean"] - b["mean"]
                z = gap / se if se > 0 else float("nan")
                cells.append(f"{gap:+.3f} ({se:.3f}), {z:+.1f}, {2 * se / b['mean']:.0%}")
            lines.append(f"| {row} | {stats[cols[0][0]][cols[0][1]]['n']} | " + " | ".join(cells) + " |")
        lines.append("")
    return "\n".join(lines)


if __name__ == "__main__":
    here = Path(__file__).resolve().parent
    print(main(Path(sys.argv[1]) if len(sys.argv) > 1 else here / "probes" / "probe_results.json"))
