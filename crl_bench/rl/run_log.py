"""``metrics.csv`` of a run: one row per update, appended; kept to one row per update on resume.

A row is appended when its update finishes and before that update's checkpoint is written, so a
run killed at any point has logged every update up to its checkpoint and maybe some after it;
:func:`keep_rows_through` (called on resume and on a fresh start) drops those, partial rows a full
disk left and older duplicates, so the log of a resumed run has each update exactly once.
"""

from __future__ import annotations

import csv
import os
from pathlib import Path

from crl_bench.files import RunFileError, write_failed

__all__ = ["append_row", "keep_rows_through"]


def append_row(path: Path, row: dict) -> None:
    """Append ``row`` to the CSV log ``path`` (written with a header when new; rewritten with a wider
    header when ``row`` brings a new column). CheckpointWriteError when the disk refuses it."""
    try:
        _append(Path(path), row)
    except OSError as e:  # a partial row is dropped on resume
        raise write_failed(Path(path), e, "metrics log") from e


def _append(path: Path, row: dict) -> None:
    new = not path.exists()
    fields = list(row)
    if not new:
        with open(path) as f:
            header = next(csv.reader(f), [])
        fields = header + [k for k in row if k not in header]
        if fields != header:  # a new column appeared: rewrite with the wider header
            with open(path, newline="") as f:
                rows = list(csv.DictReader(f))
            with open(path, "w", newline="") as f:
                w = csv.DictWriter(f, fieldnames=fields)
                w.writeheader()
                w.writerows(rows)
    with open(path, "a", newline="") as f:
        w = csv.DictWriter(f, fieldnames=fields, restval="")
        if new:
            w.writeheader()
        w.writerow(row)


def keep_rows_through(path: Path, update: int) -> None:
    """Keep the rows of updates ``1..update`` of the log ``path``, each once (the last one logged),
    in order; rows of later updates, partial rows and unparsable ones go. RunFileError for a file
    without an ``update`` column (not a metrics log)."""
    path = Path(path)
    if not path.exists():
        return
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    if not rows:
        return
    header, by_update = rows[0], {}
    if "update" not in header:
        raise RunFileError(f"{path} is not a crl-bench metrics log (no 'update' column); move it away and run the "
                           "same command again")
    col = header.index("update")
    for r in rows[1:]:
        if len(r) == len(header) and r[col].isdigit() and int(r[col]) <= update:
            by_update[int(r[col])] = r
    keep = [by_update[k] for k in sorted(by_update)]
    if keep != rows[1:]:
        tmp = path.with_suffix(".csv.tmp")
        with open(tmp, "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(header)
            w.writerows(keep)
        os.replace(tmp, path)
