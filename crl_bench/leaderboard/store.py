"""The leaderboard's database: one SQLite file in WAL mode, one row per evaluated submission.

A row is written once, in one transaction, after its evaluation finished: a crash mid-evaluation
leaves no half row (the finished cells stay on disk and the next ``submit`` resumes them). Writers
wait for each other (``busy_timeout``), so two submissions evaluated at the same time both land.
Switching a new file to WAL is the one step SQLite answers "locked" at once instead of waiting
(its deadlock rule: the switch needs an exclusive lock while another connection is writing), so
``connect`` retries that step until ``BUSY_SECONDS`` have passed.
Each row keeps its provenance: the weights' sha256, the code version, the profile, the suite
version, the date, and every metric (JSON).

What is committed is text: every write also rewrites ``<db>.jsonl`` beside the database (one row per
line, in id order, keys sorted: :func:`dump`), so a change to the board is a readable diff; a
database that is missing (a fresh clone: the ``.sqlite`` file is not in git) is rebuilt from that
file on first use (:func:`connect`), ids and dates kept.
"""

from __future__ import annotations

import json
import random
import sqlite3
import time
from contextlib import closing, contextmanager
from datetime import datetime, timezone
from pathlib import Path

SCHEMA = """
CREATE TABLE IF NOT EXISTS submissions (
    id INTEGER PRIMARY KEY AUTOINCREMENT,
    name TEXT NOT NULL,
    sha256 TEXT NOT NULL,
    architecture TEXT NOT NULL,
    input_size INTEGER NOT NULL,
    code_version TEXT NOT NULL,
    profile TEXT NOT NULL,
    suite_version TEXT NOT NULL,
    created TEXT NOT NULL,
    baseline INTEGER NOT NULL DEFAULT 0,
    metrics TEXT NOT NULL,
    UNIQUE (name, sha256, suite_version)
)
"""
BUSY_SECONDS = 60.0  # how long a writer waits for another before it gives up
COLUMNS = ("id", "name", "sha256", "architecture", "input_size", "code_version", "profile", "suite_version",
           "created", "baseline", "metrics")


class StoreError(ValueError):
    """A request the database cannot satisfy (an unknown id, a name clash); the message says why."""


def text_path(path: str | Path) -> Path:
    """The committed text mirror of the database at ``path``: ``<path without suffix>.jsonl``."""
    return Path(path).with_suffix(".jsonl")


def dump(path: str | Path) -> Path:
    """Write every row of the database at ``path`` to its text mirror (atomically); returns its path."""
    from crl_bench.files import atomic_write_bytes

    lines = [json.dumps(r, sort_keys=True) for r in rows(path)]
    out = text_path(path)
    atomic_write_bytes(out, ("\n".join(lines) + "\n" if lines else "").encode())
    return out


@contextmanager
def _transaction(con: sqlite3.Connection):
    """One write transaction (``BEGIN IMMEDIATE``: it waits for other writers), committed when the
    block ends, rolled back if it raises."""
    con.execute("BEGIN IMMEDIATE")
    try:
        yield
    except BaseException:
        con.execute("ROLLBACK")
        raise
    con.execute("COMMIT")


def _restore(con: sqlite3.Connection, text: Path) -> None:
    """Fill a new, empty database from its text mirror (ids and dates as they were)."""
    with _transaction(con):
        for n, line in enumerate(text.read_text().splitlines(), 1):
            if not line.strip():
                continue
            try:
                r = json.loads(line)
                values = [r[c] if c != "metrics" else json.dumps(r[c], sort_keys=True) for c in COLUMNS]
            except (ValueError, KeyError) as e:
                raise StoreError(f"{text}, line {n}: not a leaderboard row ({e}); restore the file from git") from None
            con.execute(f"INSERT INTO submissions ({', '.join(COLUMNS)}) VALUES ({', '.join('?' * len(COLUMNS))})",
                        values)


def connect(path: str | Path) -> sqlite3.Connection:
    """Open (creating) the database at ``path`` in WAL mode; a new one is filled from its text mirror
    (:func:`text_path`) where that exists."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fresh = not path.exists() and text_path(path).is_file()
    con = sqlite3.connect(path, timeout=BUSY_SECONDS, isolation_level=None)
    deadline = time.monotonic() + BUSY_SECONDS
    while True:
        try:
            if con.execute("PRAGMA journal_mode").fetchone()[0] != "wal":
                con.execute("PRAGMA journal_mode=WAL")
            con.execute(SCHEMA)
            if fresh and con.execute("SELECT COUNT(*) FROM submissions").fetchone()[0] == 0:
                try:
                    _restore(con, text_path(path))
                except BaseException:  # leave no empty database behind: the next call tries the text again
                    con.close()
                    for f in (path, Path(f"{path}-wal"), Path(f"{path}-shm")):
                        f.unlink(missing_ok=True)
                    raise
            return con
        except sqlite3.OperationalError as e:
            if "locked" not in str(e):
                con.close()
                raise
            if time.monotonic() > deadline:
                con.close()
                raise StoreError(f"{path} stayed locked by another writer for {BUSY_SECONDS:.0f} s: wait for "
                                 "the other submission to finish, then run this again") from e
            time.sleep(0.02 + 0.05 * random.random())


def add(path: str | Path, row: dict) -> int:
    """Insert a finished submission's row (``COLUMNS`` but ``id``/``created``); returns its id.
    The same name, weights and suite version again returns the existing row's id unchanged. The
    text mirror is rewritten after the insert, under a lock all writers take."""
    from crl_bench.files import exclusive

    with exclusive(Path(str(path) + ".lock"), f"a write to {path}"):
        row_id = _add(path, row)
        dump(path)
    return row_id


def _add(path: str | Path, row: dict) -> int:
    with closing(connect(path)) as con:
        with _transaction(con):
            found = con.execute("SELECT id FROM submissions WHERE name=? AND sha256=? AND suite_version=?",
                                (row["name"], row["sha256"], row["suite_version"])).fetchone()
            if found is not None:
                return int(found[0])
            values = {**row, "created": datetime.now(timezone.utc).isoformat(timespec="seconds"),
                      "metrics": json.dumps(row["metrics"], sort_keys=True), "baseline": int(row.get("baseline", 0))}
            cols = [c for c in COLUMNS if c != "id"]
            cur = con.execute(f"INSERT INTO submissions ({', '.join(cols)}) VALUES ({', '.join('?' * len(cols))})",
                              [values[c] for c in cols])
        return int(cur.lastrowid)


def rows(path: str | Path, suite_version: str | None = None) -> list[dict]:
    """Every row (of one suite version), metrics decoded."""
    if not Path(path).exists() and not text_path(path).is_file():
        return []
    with closing(connect(path)) as con:
        query = "SELECT * FROM submissions" + (" WHERE suite_version=?" if suite_version else "") + " ORDER BY id"
        out = con.execute(query, (suite_version,) if suite_version else ()).fetchall()
    return [{**dict(zip(COLUMNS, r)), "metrics": json.loads(r[COLUMNS.index("metrics")])} for r in out]


def add_uncertainty(path: str | Path, row_id: int, key: str, entries: dict) -> None:
    """Merge ``entries`` (``{metric: value}``) into the uncertainty entry ``key`` (``_se``,
    ``_interval95``: a key starting with ``_``) of row ``row_id``'s metrics, in one transaction, and
    rewrite the text mirror. A row's numbers never change: ``key`` must be an uncertainty entry, each
    metric must be one the row has, and a value it already holds stays (StoreError otherwise). For
    intervals computed later from a row's finished cells (``baselines/leaderboard/add_il_intervals.py``)."""
    from crl_bench.files import exclusive

    if not key.startswith("_"):
        raise StoreError(f"{key!r} is a metric, not an uncertainty entry (those start with '_'): a row's numbers "
                         "never change; submit the encoder again for new ones")
    with exclusive(Path(str(path) + ".lock"), f"a write to {path}"):
        with closing(connect(path)) as con:
            with _transaction(con):
                found = con.execute("SELECT metrics FROM submissions WHERE id=?", (int(row_id),)).fetchone()
                if found is None:
                    raise StoreError(f"no submission with id {row_id} in {path} (crl-bench leaderboard show "
                                     "lists them)")
                metrics = json.loads(found[0])
                have = metrics.setdefault(key, {})
                for metric, value in entries.items():
                    if metric not in metrics:
                        raise StoreError(f"row {row_id} has no metric {metric!r} to give a {key} entry")
                    if metric in have and have[metric] != value:
                        raise StoreError(f"row {row_id} already holds {key}[{metric!r}] = {have[metric]}; it stays")
                    have[metric] = value
                con.execute("UPDATE submissions SET metrics=? WHERE id=?", (json.dumps(metrics, sort_keys=True),
                                                                            int(row_id)))
        dump(path)


def remove(path: str | Path, row_id: int) -> None:
    """Delete row ``row_id`` (and rewrite the text mirror); StoreError when there is none."""
    from crl_bench.files import exclusive

    with exclusive(Path(str(path) + ".lock"), f"a write to {path}"):
        with closing(connect(path)) as con:
            if con.execute("DELETE FROM submissions WHERE id=?", (int(row_id),)).rowcount == 0:
                raise StoreError(f"no submission with id {row_id} in {path} (crl-bench leaderboard show lists them)")
        dump(path)
