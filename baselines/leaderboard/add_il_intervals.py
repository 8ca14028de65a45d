"""Give the board's rows their imitation metrics' 95% intervals from their finished cells.

Rows submitted before the suite computed these intervals (``crl_bench.leaderboard.suite.il_intervals``:
test houses and seeds resampled) show their imitation metrics with ± SE. Their cells, episodes
included, are still in the work directory where they were evaluated (``<work>/<sha256>/<version>/``),
so the intervals can be computed from them afterwards: this adds them to each row of the suite that
lacks them (``store.add_uncertainty``: the row's numbers stay as they are; a row whose cells are not
there is left as it is and named). Then rewrite the page with ``crl-bench leaderboard page``.

Usage: python baselines/leaderboard/add_il_intervals.py WORK [--db leaderboard/leaderboard.sqlite] [--suite small]
"""

from __future__ import annotations

import argparse
from pathlib import Path

from crl_bench.leaderboard import store
from crl_bench.leaderboard.suite import IL_LEARNER, INTERVAL_KEY, get_suite, il_intervals


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("work", type=Path, help="the work directory the rows were evaluated in")
    ap.add_argument("--db", type=Path, default=Path("leaderboard/leaderboard.sqlite"))
    ap.add_argument("--suite", default="small")
    a = ap.parse_args()
    suite = get_suite(a.suite)
    for row in store.rows(a.db, suite.version):
        have = row["metrics"].get(INTERVAL_KEY, {})
        for task in suite.il_tasks:
            root = a.work / row["sha256"] / suite.version / f"{task}-{IL_LEARNER}"
            dirs = [root / f"seed{s}" for s in suite.il_seeds]
            if not all((d / "cell.json").is_file() for d in dirs):
                print(f"row {row['id']} ({row['name']}): no finished {task} cells under {a.work}; left as it is")
                continue
            found = {k: v for k, v in il_intervals(task, dirs).items() if k in row["metrics"] and k not in have}
            if found:
                store.add_uncertainty(a.db, row["id"], INTERVAL_KEY, found)
            print(f"row {row['id']} ({row['name']}): {len(found)} intervals added")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
