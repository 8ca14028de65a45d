"""The files of a run directory: atomic writes, named errors for failed writes and for truncated or
foreign files found on resume, byte-stable safetensors.

Every checkpoint, manifest, cell result and episode log is written by :func:`atomic_write_bytes`
(a temp file in the same directory, fsync, ``os.replace``), so a reader finds the old file or the
whole new one, never part of one, even after ``kill -9``. A write that fails (a full disk, an I/O
error) raises :class:`CheckpointWriteError` naming the file and leaves the previous file as it was.
A file that is nevertheless truncated, corrupt or not ours (copied by hand, another tool's) is
reported by :func:`load_json` / :func:`load_jsonl` as a :class:`RunFileError` naming the file and
the fix, never as a bare ``JSONDecodeError``.

safetensors writes its header metadata in hash-map order, which changes from process to process;
:func:`stable_safetensors` sorts it, so two runs with one seed write byte-identical files.
"""

from __future__ import annotations

import errno
import json
import os
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

__all__ = ["CheckpointWriteError", "NamedError", "RunFileError", "atomic_write_bytes", "exclusive", "load_json",
           "load_jsonl", "remove_stale_temp_files", "stable_safetensors", "write_failed"]


class NamedError(Exception):
    """A failure whose message names the problem and the fix: the CLI prints it without a traceback."""


class RunFileError(ValueError):
    """A file of a run directory is truncated, corrupt or foreign; the message names it and the fix."""


class CheckpointWriteError(NamedError, OSError):
    """Writing a checkpoint or another run file failed (disk full, I/O error); the previous file is kept.

    ``path`` is the file that could not be written; ``errno`` that of the failure.
    """

    def __init__(self, message: str, path: Path, err: int | None = None):
        super().__init__(message)
        self.path, self.errno = Path(path), err

    def __str__(self) -> str:
        return str(self.args[0])


def _reason(e: OSError) -> str:
    name = errno.errorcode.get(e.errno, "") if e.errno is not None else ""
    text = e.strerror or str(e)
    return f"{name}: {text}" if name else text


def write_failed(path: Path, e: OSError, what: str = "file") -> CheckpointWriteError:
    """The :class:`CheckpointWriteError` of a failed write of ``path`` (``what``: what it is)."""
    fix = ("free disk space" if e.errno in (errno.ENOSPC, errno.EDQUOT) else "check the file system")
    return CheckpointWriteError(f"could not write the {what} {path} ({_reason(e)}); the previous {path.name}, if "
                                f"any, is unchanged: {fix}, then run the same command again (pretraining: with "
                                "--resume)", path, e.errno)


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically: a temp file in the same directory, fsync, replace.

    Readers see either the old file or the complete new one, never a partial write. The parent
    directory is created if needed and fsynced after the rename where the OS allows it.

    Raises:
        CheckpointWriteError: the write, fsync or rename failed (e.g. ``ENOSPC``); the temp file is
            removed and ``path`` keeps its previous content.
    """
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    except OSError as e:
        raise write_failed(path, e) from e
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException as e:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        if isinstance(e, OSError) and not isinstance(e, CheckpointWriteError):
            raise write_failed(path, e) from e
        raise
    try:
        dir_fd = os.open(path.parent, os.O_RDONLY)
    except OSError:  # pragma: no cover - e.g. Windows
        return
    try:
        os.fsync(dir_fd)
    except OSError:  # pragma: no cover
        pass
    finally:
        os.close(dir_fd)


def remove_stale_temp_files(path: str | os.PathLike) -> list[Path]:
    """Delete the temp files a killed :func:`atomic_write_bytes` of ``path`` left behind; returns them.

    Call it only where nothing else is writing ``path`` (a run directory has one writer).
    """
    path = Path(path)
    stale = sorted(path.parent.glob(f".{path.name}.*.tmp")) if path.parent.is_dir() else []
    for p in stale:
        try:
            p.unlink()
        except OSError:
            pass
    return stale


def stable_safetensors(blob: bytes) -> bytes:
    """``blob`` (a safetensors file) with its header metadata in sorted key order: byte-stable output.

    Only the order of the ``__metadata__`` entries changes (same bytes otherwise, same length); a
    header this cannot rewrite in place comes back unchanged.
    """
    n = int.from_bytes(blob[:8], "little")
    header = json.loads(blob[8: 8 + n])
    meta = header.get("__metadata__")
    if not meta:
        return blob
    header["__metadata__"] = dict(sorted(meta.items()))
    text = json.dumps(header, separators=(",", ":"), ensure_ascii=False).encode()
    if len(text) > n:  # pragma: no cover - serde and json escape alike for our metadata
        return blob
    return blob[:8] + text + b" " * (n - len(text)) + blob[8 + n:]


def load_json(path: str | os.PathLike, fix: str) -> Any:
    """The JSON content of ``path``; a :class:`RunFileError` naming the file and ``fix`` if it is
    missing, not UTF-8, truncated or not JSON."""
    path = Path(path)
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise RunFileError(f"missing file {path}; {fix}") from None
    except (UnicodeDecodeError, json.JSONDecodeError) as e:
        raise RunFileError(f"{path} is truncated or not a crl-bench file ({e}); {fix}") from None


def load_jsonl(path: str | os.PathLike, fix: str, required: tuple[str, ...] = ()) -> list[dict]:
    """The records of a JSON-lines file; a :class:`RunFileError` naming the file, the line and ``fix``
    if a line is truncated or not JSON, or a record is not an object with the ``required`` keys."""
    path = Path(path)
    try:
        lines = path.read_text(encoding="utf-8").splitlines()
    except UnicodeDecodeError as e:
        raise RunFileError(f"{path} is not a text file ({e}); {fix}") from None
    out = []
    for k, line in enumerate(lines, start=1):
        if not line.strip():
            continue
        try:
            rec = json.loads(line)
        except json.JSONDecodeError as e:
            raise RunFileError(f"{path} line {k} is truncated or not JSON ({e}); {fix}") from None
        missing = [key for key in required if not isinstance(rec, dict) or key not in rec]
        if missing:
            raise RunFileError(f"{path} line {k} is not a crl-bench record (no {missing[0]!r}); {fix}")
        out.append(rec)
    return out


@contextmanager
def exclusive(path: str | os.PathLike, what: str, wait: bool = True) -> Iterator[bool]:
    """Hold an exclusive advisory lock on the file ``path`` (created) for the ``with`` block.

    Processes on this machine that lock the same file run their blocks one at a time; a second one
    says that it waits (``what`` names the work) and goes on when the first is done. The kernel
    drops the lock when its holder dies, so a killed process never leaves it held. With
    ``wait=False`` a held lock is not waited for: the block runs at once and the ``with`` value is
    False (True when the lock was taken), so the caller can do other work first."""
    import fcntl

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "a+") as fh:
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            if not wait:
                yield False
                return
            print(f"waiting for another process to finish {what} (lock {path}) ...", flush=True)
            fcntl.flock(fh, fcntl.LOCK_EX)
        try:
            yield True
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)
