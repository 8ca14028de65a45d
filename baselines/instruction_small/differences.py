"""Each encoder's row minus the others' in a study's tables (``il_results.json``): per task, learner and
split, the difference of the mean SPL (or ``--metric``) of two methods with their combined standard
error (sqrt(se_a^2 + se_b^2): the seeds of two rows are independent runs, so unpaired) and the
difference in units of it. Shuffled-instruction rows and rows with one seed are left out (no
standard error); the controls' gaps (paired by seed) are in ``il_results.md`` itself.

Usage: python baselines/instruction_small/differences.py [IL_RESULTS_JSON] [--metric spl] [--out FILE.md]
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

ORDER = ["crl", "random", "atc", "rnd", "scratch", "imagenet", "random-init", "blind", "random-agent"]
"""Row order: Table 2's encoders, then the controls; other methods follow, by name."""


def differences(results: dict, metric: str = "spl") -> list[dict]:
    """One record per (task, learner, split, method a, method b) with a before b in :data:`ORDER`."""
    rows: dict[tuple[str, str, str], dict[str, dict]] = {}
    for key, metrics in results.items():
        if key.startswith("gaps/"):  # the controls' paired gaps, already in il_results.md
            continue
        task, learner, method, split = key.split("/")
        if "(" in method or metric not in metrics or metrics[metric]["n"] < 2:
            continue
        # the random agent has no learner: compare it with every learner's rows of its task
        learners = {k.split("/")[1] for k in results if k.startswith(task + "/")} - {"none"}
        for lr in (learners if method == "random-agent" else {learner}):
            rows.setdefault((task, lr, split), {})[method] = metrics[metric]
    rank = {m: i for i, m in enumerate(ORDER)}
    out = []
    for (task, learner, split), by_method in sorted(rows.items()):
        methods = sorted(by_method, key=lambda m: (rank.get(m, len(ORDER)), m))
        for i, a in enumerate(methods):
            for b in methods[i + 1:]:
                ma, mb = by_method[a], by_method[b]
                se = math.sqrt(ma["se"] ** 2 + mb["se"] ** 2)
                diff = ma["mean"] - mb["mean"]
                in_se = diff / se if se > 0 else (math.copysign(math.inf, diff) if diff else 0.0)
                out.append({"task": task, "learner": learner, "split": split, "a": a, "b": b,
                            "diff": diff, "se": se, "in_se": in_se})
    return out


def markdown(records: list[dict], metric: str) -> str:
    """A table of :func:`differences`' records."""
    lines = [f"{metric}: row a minus row b, mean over seeds (combined standard error; difference / SE)", "",
             "| task | learner | split | a | b | a - b | SE | a - b in SE |", "|---|---|---|---|---|---:|---:|---:|"]
    for r in records:
        lines.append(f"| {r['task']} | {r['learner']} | {r['split']} | {r['a']} | {r['b']} | {r['diff']:+.3f} "
                     f"| {r['se']:.3f} | {r['in_se']:+.1f} |")
    return "\n".join(lines) + "\n"


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("results", type=Path, nargs="?", default=Path("baselines/instruction_small/il_results.json"))
    p.add_argument("--metric", default="spl")
    p.add_argument("--out", type=Path, default=None)
    args = p.parse_args()
    text = markdown(differences(json.loads(args.results.read_text()), args.metric), args.metric)
    if args.out:
        args.out.write_text(text)
    print(text, end="")


if __name__ == "__main__":
    main()
