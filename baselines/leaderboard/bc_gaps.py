"""Which pairs of the board's rows BC separates, paired on the test houses.

For each pair of one suite version's rows (default: the default suite's) and each BC metric: the
gap of their means with a 95% interval whose replicates draw the test houses once for both rows
(paired: a hard house is hard for both) and each row's BC seeds independently
(``crl_bench.bootstrap``), from the rows' finished cells (episodes) in WORK. Writes the pairs whose
interval excludes 0, and how many pairs there are: at 95%, about 1 pair in 20 excludes 0 by chance
alone.

Usage: python baselines/leaderboard/bc_gaps.py WORK [OUT.md] [--version V]   (WORK: where the rows were
evaluated; V: a suite version, e.g. small-v2)
"""

from __future__ import annotations

import argparse
import itertools
from pathlib import Path

import numpy as np

from crl_bench.bootstrap import cluster_counts, cluster_means, interval, seed_means
from crl_bench.files import load_jsonl
from crl_bench.harness.tables import house_of
from crl_bench.leaderboard import store
from crl_bench.leaderboard.suite import get_suite

N_BOOT = 2000
METRICS = ("spl", "success", "ndtw")
SPLITS = ("val_unseen", "val_seen")


def main(work: Path, out: Path | None, version: str) -> int:
    rows = store.rows("leaderboard/leaderboard.sqlite", version)
    lines = [f"# BC gaps between the board's rows ({version}), paired on test houses", "",
             f"`python baselines/leaderboard/bc_gaps.py {work} --version {version}`; {len(rows)} rows, "
             f"{len(rows) * (len(rows) - 1) // 2} pairs; {N_BOOT} replicates, houses paired, BC seeds resampled.", ""]
    for split in SPLITS:
        files = {r["name"]: [d / f"episodes_{split}.jsonl" for d in
                             sorted((work / r["sha256"] / version / "instructionnav-bc").glob("seed*"))] for r in rows}
        if not all(f.is_file() for v in files.values() for f in v):
            continue  # a split this version does not evaluate
        recs = {n: [load_jsonl(f, f"delete {f.parent} to evaluate it again", required=("episode_id",)) for f in v]
                for n, v in files.items()}
        index = {h: k for k, h in enumerate(sorted({house_of(e["episode_id"]) for v in recs.values()
                                                    for s in v for e in s}))}
        houses = {n: [np.array([index[house_of(e["episode_id"])] for e in s], dtype=np.int64) for s in v]
                  for n, v in recs.items()}
        episodes = sum(len(s) for s in next(iter(recs.values()))) // len(next(iter(recs.values())))
        pairs = list(itertools.combinations(recs, 2))
        for metric in METRICS:
            rng = np.random.default_rng(0)  # every metric the same house draws
            counts = cluster_counts(len(index), N_BOOT, rng)
            reps = {n: seed_means([cluster_means(h, [e[metric] for e in s], counts) for h, s in zip(houses[n], v)], rng)
                    for n, v in recs.items()}
            means = {n: float(np.mean([np.mean([e[metric] for e in s]) for s in v])) for n, v in recs.items()}
            found = []
            for a, b in pairs:
                lo, hi = interval(reps[a] - reps[b])
                if lo > 0 or hi < 0:
                    found.append(f"- {a} - {b}: {means[a] - means[b]:+.3f} [{lo:+.3f}, {hi:+.3f}]")
            lines += [f"## {split} {metric} ({episodes} episodes in {len(index)} houses): {len(found)} of "
                      f"{len(pairs)} pairs exclude 0 (~{len(pairs) / 20:.1f} expected by chance)", "", *found, ""]
    text = "\n".join(lines)
    print(text)
    if out is not None:
        out.write_text(text)
    return 0


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("work", type=Path, help="where the rows were evaluated (a clone's leaderboard/work)")
    parser.add_argument("out", type=Path, nargs="?", help="also write the Markdown here")
    parser.add_argument("--version", default=get_suite("small").version, help="a suite version, e.g. small-v2")
    args = parser.parse_args()
    raise SystemExit(main(args.work, args.out, args.version))
