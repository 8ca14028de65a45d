"""kill -9 at random points, then the same command again: nothing lost, nothing done twice, and the
files of a run that was never stopped, byte for byte.

Each trial runs the real CLI (smoke profile, CPU backend) in a subprocess and kills its main
process (SIGKILL) at a seeded random point (:mod:`faults`): a ``crl-bench pretrain --resume`` run,
one ``crl-bench run`` cell (the sweep's other cells already done) or the whole sweep of three cells
(pretraining done). After each kill every checkpoint, policy, encoder, cell result and episode log
on disk must load and the env workers must be gone; the resumed run must leave every cell and
encoder of the uninterrupted reference (none lost, none extra), finished cells untouched (none done
twice), each ``metrics.csv`` with the reference's (update, frames) rows once each (so the same
final frame count), and, because checkpoints hold the envs' states and every RNG
(:mod:`crl_bench.rl.resume`), byte-identical tables, episode logs, policies, encoders, checkpoints
and metric values (wall-clock columns aside). The quick variant runs one trial of each kind; the
long one (``pytest -m long``) ten, with one or two kills each.
"""

from __future__ import annotations

import json
import os
import shutil
import time
from pathlib import Path

import numpy as np
import pytest

from reliability.faults import SMOKE_PRETRAIN, SMOKE_RUN, compare, early, kill_trial

KINDS = ("pretrain", "cell", "sweep")


def prepare(kind: str, ref: Path, tmp: Path) -> tuple[list[str], Path, Path]:
    """(command, run directory, its uninterrupted reference) of a trial of ``kind`` in ``tmp``."""
    tmp.mkdir(parents=True, exist_ok=True)
    if kind == "pretrain":
        out = tmp / "pretrain"
        return SMOKE_PRETRAIN + ["--out", str(out)], out, ref / "pretrain" / "crl-smoke"
    out = tmp / "run"
    shutil.copytree(ref / "pretrain", out / "pretrain")  # the sweep's encoder is done: the kills hit cells
    if kind == "cell":  # one cell to train, the other two done
        for seed in (1, 2):
            rel = Path("cells", "crl", "objectnav", f"seed{seed}")
            shutil.copytree(ref / rel, out / rel)
    return SMOKE_RUN + ["--out", str(out)], out, ref


def assert_nothing_lost(c, out: Path, ref: Path) -> None:
    assert not c.lost, f"lost: {c.lost}"
    assert not c.extra, f"cells or encoders not in the uninterrupted run: {c.extra}"
    assert not c.bad_rows, f"metrics.csv rows missing, duplicated or out of order: {c.bad_rows}"
    for m in ref.rglob("metrics.csv"):  # the final frame counts
        last = lambda p: p.read_text().splitlines()[-1].split(",")[1]  # noqa: E731
        assert last(out / m.relative_to(ref)) == last(m)


def test_two_uninterrupted_runs_are_byte_identical(smoke_runs):
    smoke_reference, out = smoke_runs
    c = compare(out, smoke_reference)
    assert_nothing_lost(c, out, smoke_reference)
    assert not c.differ, f"two runs with one seed differ in {c.differ}"
    for name in ("results.md", "results.csv", "results.json"):
        assert (out / name).read_bytes() == (smoke_reference / name).read_bytes()


@pytest.mark.parametrize("kind", KINDS)
def test_a_killed_run_resumes_to_the_uninterrupted_runs_files(kind, smoke_reference, tmp_path):
    args, out, ref = prepare(kind, smoke_reference, tmp_path)
    trial = kill_trial(args, out, ref, np.random.default_rng(KINDS.index(kind)), kills=1, draw=early)
    assert trial.kills == 1 and trial.resumes == 1, trial
    assert trial.files_loaded > 0
    assert_nothing_lost(trial.comparison, out, ref)
    assert not trial.comparison.differ, f"the resumed run differs from the uninterrupted one: {trial.comparison.differ}"


@pytest.mark.long
@pytest.mark.parametrize("kind", KINDS)
def test_long_ten_trials_of_kills_at_random_points(kind, smoke_reference, tmp_path):
    rng = np.random.default_rng(1000 + KINDS.index(kind))
    figures = {"kind": kind, "trials": 0, "kills": 0, "resumes": 0, "files_loaded": 0, "lost": 0, "extra": 0,
               "bad_rows": 0, "differ": 0, "points": [], "seconds": 0.0}
    t0 = time.perf_counter()
    for k in range(10):
        args, out, ref = prepare(kind, smoke_reference, tmp_path / f"trial{k}")
        trial = kill_trial(args, out, ref, rng, kills=int(rng.integers(1, 3)))
        c = trial.comparison
        figures["trials"] += 1
        for key in ("kills", "resumes", "files_loaded"):
            figures[key] += getattr(trial, key)
        for key in ("lost", "extra", "bad_rows", "differ"):
            figures[key] += len(getattr(c, key))
        figures["points"].append(trial.points)
        assert_nothing_lost(c, out, ref)
        shutil.rmtree(tmp_path / f"trial{k}")
    figures["seconds"] = round(time.perf_counter() - t0, 1)
    print("\nreliability figures:", json.dumps(figures))
    if os.environ.get("CRL_RELIABILITY_REPORT"):
        with open(os.environ["CRL_RELIABILITY_REPORT"], "a") as f:
            f.write(json.dumps(figures) + "\n")
    assert figures["differ"] == 0, figures
