"""The evaluation's resume and locks. A submission killed mid-evaluation (``kill -9`` of
``python leaderboard/submit.py submit`` once the
first of the ``smoke`` suite's two cells finished) leaves the store as it was, and ``submit`` again
keeps the finished cell (not run again), runs the other and lands exactly one row, whose metrics
are the two cells' means; a third ``submit`` runs nothing and leaves that one row. Cells of another
code version are not resumed (a named error, the store and cells untouched), and the same weights
submitted twice at once are evaluated once, both submissions landing."""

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
from crl_bench.leaderboard.suite import CELL_FILE, STAMP_FILE, cell_dirs, get_suite
from crl_bench.leaderboard.validate import check
from crl_bench.models.encoders import make_encoder

ROOT = Path(__file__).resolve().parents[2]
SUITE = get_suite("smoke")
OTHER = {"name": "earlier", "sha256": "0" * 64, "architecture": "small_cnn", "input_size": 64, "code_version": "c",
         "profile": "smoke", "suite_version": SUITE.version, "metrics": {"pointnav_softspl": 0.5}}


def submit(sub: Path, db: Path, work: Path, log: Path, name: str = "killed") -> subprocess.Popen:
    """``python leaderboard/submit.py submit`` (the user's command) as its own process."""
    args = [sys.executable, str(ROOT / "leaderboard" / "submit.py"), "submit", str(sub), "--name", name,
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


def test_cells_of_another_code_version_are_not_resumed(tmp_path, capsys):
    torch.manual_seed(0)
    save_encoder(tmp_path / "sub", make_encoder("small_cnn", 64), {"method": "test"})
    sub, db, work = tmp_path / "sub", tmp_path / "lb.sqlite", tmp_path / "work"
    first = cell_dirs(check(sub).sha256, SUITE, work)[0]
    first.mkdir(parents=True)
    (first / CELL_FILE).write_text(json.dumps({"softspl": 0.5, "spl": 0.5, "success": 0.5}))
    (first.parent.parent / STAMP_FILE).write_text(json.dumps({"code_version": "0.1.0+0000000"}))
    store.add(db, OTHER)
    earlier, cell = store.rows(db), (first / CELL_FILE).read_bytes()
    assert main(["leaderboard", "submit", str(sub), "--name", "mixed", "--suite", "smoke", "--db", str(db),
                 "--work", str(work)]) != 0
    err = capsys.readouterr().err
    assert "computed by code version 0.1.0+0000000" in err and "Delete" in err, err
    assert store.rows(db) == earlier and (first / CELL_FILE).read_bytes() == cell
    assert not cell_dirs(check(sub).sha256, SUITE, work)[1].exists()  # nothing ran


def test_the_same_weights_submitted_twice_at_once_are_evaluated_once(tmp_path):
    torch.manual_seed(1)
    save_encoder(tmp_path / "sub", make_encoder("small_cnn", 64), {"method": "test"})
    sub, db, work = tmp_path / "sub", tmp_path / "lb.sqlite", tmp_path / "work"
    logs = [tmp_path / f"twin{k}.log" for k in range(2)]
    procs = [submit(sub, db, work, log, name=f"twin{k}") for k, log in enumerate(logs)]
    assert [p.wait(900) for p in procs] == [0, 0], [log.read_text()[-3000:] for log in logs]
    texts = [log.read_text() for log in logs]
    waited = [t for t in texts if "waiting for another process to finish the evaluation" in t]
    assert len(waited) == 1 and "2 of 2 cells finished" in waited[0], texts  # the second read the first's cells
    rows = store.rows(db)
    assert sorted(r["name"] for r in rows) == ["twin0", "twin1"]
    assert rows[0]["metrics"] == rows[1]["metrics"]
