"""``crl-bench leaderboard`` (and ``python leaderboard/submit.py``): check, submit, show, remove, page."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Annotated, Literal

import tyro

from crl_bench.leaderboard import page as P
from crl_bench.leaderboard import store
from crl_bench.leaderboard.suite import SUITES, get_suite

DEFAULT_DB = Path("leaderboard/leaderboard.sqlite")
"""The database of the repository's board."""
DEFAULT_WORK = Path("leaderboard/work")
"""Where evaluations run (cells, shared probe data); ignored by git."""


def leaderboard(action: Annotated[Literal["check", "submit", "show", "remove", "page"], tyro.conf.Positional],
                target: Annotated[str | None, tyro.conf.Positional] = None,
                name: str | None = None, suite: str = "small", db: Path = DEFAULT_DB, work: Path = DEFAULT_WORK,
                out: Path = Path("leaderboard/page"), baseline: bool = False, jobs: int = 0) -> int:
    """The leaderboard: validate, evaluate and rank submitted encoders (no submitted code runs).

    Args:
        action: check DIR|FILE.onnx (validation only, seconds); submit DIR|FILE.onnx --name NAME
            (validate, evaluate, store); show (the ranked table); remove ID; page --out DIR
            (index.html + leaderboard.md).
        target: the encoder directory or ONNX file (check, submit) or the row id (remove).
        name: the submission's name (submit).
        suite: the evaluation suite (small: probes and InstructionNav imitation; small-rl: the first
            board's RL cells; smoke, smoke-il: tests).
        db: the SQLite database.
        work: the evaluation's working directory (finished cells are resumed).
        out: the page's directory (page).
        baseline: mark the row as a baseline of ``baselines/`` (submit).
        jobs: imitation cells evaluated side by side, one process each (submit; 0: one per CPU
            core). Any value gives the same numbers.
    """
    s = get_suite(suite)
    if action in ("check", "submit"):
        from crl_bench.leaderboard.validate import check

        if target is None:
            raise ValueError(f"leaderboard {action} needs the encoder directory or .onnx file: crl-bench leaderboard "
                             f"{action} DIR")
        sub = check(target, input_sizes=(s.input_size,))
        print(f"ok: {sub.architecture}, {sub.input_size} px, sha256 {sub.sha256[:16]}")
        if action == "check":
            return 0
        if not name:
            raise ValueError("leaderboard submit needs --name NAME")
        from crl_bench.leaderboard.suite import evaluate
        from crl_bench.probes.data import code_version

        if jobs < 0:
            raise ValueError(f"--jobs must be >= 0 (0: one per CPU core), got {jobs}")
        code = code_version()
        metrics = evaluate(sub, s, work, code_version=code, jobs=jobs or os.cpu_count() or 1)
        row_id = store.add(db, {"name": name, "sha256": sub.sha256, "architecture": sub.architecture,
                                "input_size": sub.input_size, "code_version": code, "profile": s.profile,
                                "suite_version": s.version, "baseline": baseline, "metrics": metrics})
        print(f"stored as id {row_id}")
        action = "show"
    if action == "remove":
        if target is None or not str(target).isdigit():
            raise ValueError("leaderboard remove needs the row id: crl-bench leaderboard remove ID")
        store.remove(db, int(target))
        print(f"removed {target}")
        return 0
    if action == "page":
        out.mkdir(parents=True, exist_ok=True)
        by_version: dict[str, list[dict]] = {}
        for r in store.rows(db):
            by_version.setdefault(r["suite_version"], []).append(r)
        rows = by_version.pop(s.version, [])
        primary = {x.version: x.primary for x in SUITES.values()}  # a version no suite names: the current metric
        shown = {x.version: x.shown for x in SUITES.values()}  # ... and every metric
        older = {v: primary.get(v, s.primary) for v in sorted(by_version)}
        (out / "leaderboard.md").write_text(P.markdown(rows, s.primary, s.version, s.shown))
        print(f"wrote {P.write_page(rows, s.primary, s.version, out / 'index.html', older, s.shown)} and "
              f"{out / 'leaderboard.md'}")
        for version, metric in older.items():  # rows of other suite versions stay on the page, under theirs
            (out / f"{version}.md").write_text(P.markdown(by_version[version], metric, version, shown.get(version)))
            P.write_page(by_version[version], metric, version, out / f"{version}.html", columns=shown.get(version))
            print(f"wrote {out / f'{version}.html'} ({version}'s rows)")
        return 0
    print(P.markdown(store.rows(db, s.version), s.primary, s.version, s.shown))
    return 0
