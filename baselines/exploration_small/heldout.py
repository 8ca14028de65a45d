"""The held-out exploration evaluation of the study: the reference agents and the policy of every
finished run in RUNS (those whose method trains one), on the same start poses of the first HOUSES ``val``
houses, 500 steps, one table (`crl_bench.harness.exploration`). Each (agent, run) is cached as
OUT/episodes/<name>.jsonl's summary in OUT/parts/<name>.json, so a killed evaluation resumes; the
cached parts of runs no longer in RUNS (checkpoints not kept) join the table as they are.

    python baselines/exploration_small/heldout.py RUNS OUT [HOUSES]
"""

import json
import sys
from pathlib import Path

from crl_bench.harness import exploration as X
from crl_bench.harness.evaluate import write_records


def main(runs: Path, out: Path, houses: int | None) -> None:
    jobs = [(name, None) for name in X.REFERENCE_AGENTS]
    for run in sorted(p for p in runs.iterdir() if (p / "config.json").is_file()):
        if not (run / "encoder" / "manifest.json").is_file():  # still training: its checkpoint is not the last
            print(f"skip {run.name}: not finished")
            continue
        try:
            X.policy_agent(run)
        except Exception as err:  # a method without a policy (random explorers)
            print(f"skip {run.name}: {err}")
            continue
        jobs.append((None, run))
    results: dict[str, list[dict]] = {}
    (out / "parts").mkdir(parents=True, exist_ok=True)
    stems = [run.name if run is not None else name for name, run in jobs]
    for part in sorted((out / "parts").glob("*.json")):  # runs evaluated before whose checkpoints are gone
        if part.stem not in stems:
            jobs.append((part.stem, None))
            stems.append(part.stem)
    for (name, run), stem in zip(jobs, stems):
        part = out / "parts" / f"{stem}.json"
        if part.is_file():
            label, summ = json.loads(part.read_text())
        else:
            records, label = X.evaluate_agent(name, run, episodes=houses)
            summ = X.summary(records)
            write_records(records, out / "episodes" / f"{stem}.jsonl")
            part.write_text(json.dumps([label, summ]))
        results.setdefault(label, []).append(summ)
    print(X.table(results)[0])
    print(f"wrote {X.write_table(results, out)}")


if __name__ == "__main__":
    main(Path(sys.argv[1]), Path(sys.argv[2]), int(sys.argv[3]) if len(sys.argv) > 3 else None)
