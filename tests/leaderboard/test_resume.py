"""A submission killed mid-evaluation (``kill -9`` of ``python leaderboard/submit.py submit`` once the
first of the ``smoke`` suite's two cells finished) leaves the store as it was, and ``submit`` again
keeps the finished cell (not run again), runs the other and lands exactly one row, whose metrics
are the two cells' means; a third ``submit`` runs nothing and leaves that one row."""

from __future__ import annotations

import json
import sqlite3
import subprocess
import sys
import time
from contextlib import closing
from pathlib import Path

import torch

from crl_bench.checkpoint import save_encoder
from crl_bench.cli import main
from crl_bench.leaderboard import store
from crl_bench.leaderboard.suite import CELL_FILE, cell_dirs, get_suite
from crl_bench.leaderboard.validate import check
from crl_bench.models.encoders import make_encoder

ROOT = Path(__file__).resolve().parents[2]
SUITE = get_suite("smoke")
OTHER = {"name": "earlier", "sha256": "0" * 64, "architecture": "small_cnn", "input_size": 64, "code_version": "c",
         "profile": "smoke", "suite_version": SUITE.version, "metrics": {"pointnav_softspl": 0.5}}


def submit(sub: Path, db: Path, work: Path, log: Path) -> subprocess.Popen:
    """``python leaderboard/submit.py submit`` (the user's command) as its own process."""
    args = [sys.executable, str(ROOT / "leaderboard" / "submit.py"), "submit", str(sub), "--name", "killed",
            "--suite", "smoke", "--db", str(db), "--work", str(work)]
    with open(log, "w") as out:
        return subprocess.Popen(args, cwd=log.parent, stdout=out, stderr=subprocess.STDOUT)


def test_a_killed_submission_leaves_no_row_and_submit_resumes_its_finished_cells(tmp_path, capsys):
    torch.manual_seed(0)
    save_encoder(tmp_path / "sub", make_encoder("small_cnn", 64), {"method": "test"})
    sub, db, work = tmp_path / "sub", tmp_path / "lb.sqlite", tmp_path / "work"
    first, second = (d / CELL_FILE for d in cell_dirs(check(sub).sha256, SUITE, work))
    store.add(db, OTHER)
    earlier = store.rows(db)

    proc = submit(sub, db, work, tmp_path / "killed.log")
    deadline = time.monotonic() + 900
    while not first.exists() and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.05)
    proc.kill()  # SIGKILL: no handler, no clean-up, as a crash or an out-of-memory kill
    proc.wait(60)
    log = (tmp_path / "killed.log").read_text()
    assert first.exists() and proc.returncode == -9, f"killed before its first cell finished?\n{log[-3000:]}"
    assert not second.exists(), "the second cell finished before the kill: nothing was left to resume"
    assert store.rows(db) == earlier, "the killed evaluation wrote to the store"
    with closing(sqlite3.connect(db)) as con:
        assert con.execute("PRAGMA integrity_check").fetchone() == ("ok",)
    kept = (first.read_bytes(), first.stat().st_mtime_ns)

    resumed = tmp_path / "resumed.log"
    assert submit(sub, db, work, resumed).wait(900) == 0, resumed.read_text()[-3000:]
    assert "1 of 2 cells finished" in resumed.read_text()
    assert (first.read_bytes(), first.stat().st_mtime_ns) == kept and second.exists()  # kept, not run again
    rows = store.rows(db)
    assert [r["name"] for r in rows] == ["earlier", "killed"], rows
    # once more, in this process: every cell finished, nothing runs, still the one row
    assert main(["leaderboard", "submit", str(sub), "--name", "killed", "--suite", "smoke", "--db", str(db),
                 "--work", str(work)]) == 0
    assert "2 of 2 cells finished" in capsys.readouterr().out and store.rows(db) == rows
    cells = [json.loads(p.read_text()) for p in (first, second)]
    for metric in ("softspl", "spl", "success"):
        expected = sum(c[metric] for c in cells) / 2
        assert abs(rows[1]["metrics"][f"pointnav_{metric}"] - expected) < 1e-9
