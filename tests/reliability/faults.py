"""Fault injection for the reliability tests: run the real ``crl-bench`` CLI in a subprocess, kill -9
it at a seeded random point, resume it with the same command, and compare what it leaves with an
uninterrupted run's files.

A kill point is a *progress* count (rows in every ``metrics.csv`` under the run directory plus its
finished files: encoder manifests, policies, episode logs, cell results; see :func:`progress`) drawn
between the run's progress now and the uninterrupted run's final count, plus a random delay of up to
half a second after it is reached, so kills land in every phase: start-up, a rollout, a checkpoint
write, an encoder export, an evaluation, between two cells.
"""

from __future__ import annotations

import csv
import hashlib
import json
import os
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
"""The repository whose code the subprocesses run (PYTHONPATH), the same as the tests'."""
SMOKE_RUN = ["run", "--method", "crl", "--task", "objectnav", "--profile", "smoke", "--seeds", "3"]
"""The sweep of the tests: pretraining (crl, smoke) and three downstream cells (objectnav seeds 0-2)."""
SMOKE_PRETRAIN = ["pretrain", "--method", "crl", "--profile", "smoke", "--resume"]
"""The pretraining run of the tests (the same config as the sweep's pretraining)."""
TABLES = ("results.md", "results.csv", "results.json")
FINISHED = ("manifest.json", "policy.safetensors", "episodes.jsonl", "cell.json")


def cli_env() -> dict:
    """The environment of a CLI subprocess: this repository first on the path, one OpenMP thread."""
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT)] + ([env["PYTHONPATH"]] if env.get("PYTHONPATH") else []))
    env.setdefault("OMP_NUM_THREADS", "1")
    return env


def start(args: list[str], log: Path) -> subprocess.Popen:
    """``crl-bench ARGS`` (``python -m crl_bench.cli``) in its own session, output appended to ``log``."""
    with open(log, "ab") as f:
        return subprocess.Popen([sys.executable, "-m", "crl_bench.cli", *args], cwd=log.parent, env=cli_env(),
                                stdout=f, stderr=subprocess.STDOUT, start_new_session=True)


def tail(log: Path, n: int = 3000) -> str:
    return log.read_text(errors="replace")[-n:] if log.exists() else ""


def run_cli(args: list[str], log: Path, timeout: float = 900) -> None:
    """Run ``crl-bench ARGS`` to its end; fails the test unless it exits 0."""
    run_clis([(args, log)], timeout)


def run_clis(commands: list[tuple[list[str], Path]], timeout: float = 900) -> None:
    """Run several ``crl-bench`` commands ``(args, log)`` side by side to their ends; each must exit 0."""
    procs = [(start(args, log), args, log) for args, log in commands]
    end = time.monotonic() + timeout
    for p, args, log in procs:
        try:
            rc = p.wait(max(1.0, end - time.monotonic()))
        except subprocess.TimeoutExpired:
            for q, _, _ in procs:
                kill_session(q.pid)
            raise AssertionError(f"crl-bench {' '.join(args)} ran over {timeout} s\n{tail(log)}") from None
        assert rc == 0, f"crl-bench {' '.join(args)} exited {rc}\n{tail(log)}"


def session_pids(sid: int) -> list[int]:
    """Processes of session ``sid`` (the CLI and the env workers and forkserver it started)."""
    pids = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                stat = (d / "stat").read_text()
            except OSError:
                continue
            fields = stat[stat.rindex(")") + 2:].split()
            if int(fields[3]) == sid and fields[0] != "Z":
                pids.append(int(d.name))
    return pids


def kill_session(sid: int) -> None:
    """SIGKILL what is left of a session started by :func:`start` (its processes only)."""
    for pid in session_pids(sid):
        try:
            os.kill(pid, signal.SIGKILL)
        except ProcessLookupError:
            pass


def wait_orphans_gone(sid: int, timeout: float = 60.0) -> list[int]:
    """Wait until the processes a killed CLI left (env workers) have exited; returns those that did not."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        left = session_pids(sid)
        if not left:
            return []
        time.sleep(0.2)
    left = session_pids(sid)
    kill_session(sid)
    return left


def progress(out: Path) -> int:
    """How far a run has got: rows in every ``metrics.csv`` under ``out`` plus its finished files."""
    if not out.exists():
        return 0
    n = 0
    for m in out.rglob("metrics.csv"):
        try:
            n += max(0, m.read_bytes().count(b"\n") - 1)
        except OSError:
            pass
    return n + sum(1 for name in FINISHED for _ in out.rglob(name))


def kill_at(args: list[str], out: Path, log: Path, target: int, delay: float, timeout: float = 900) -> bool:
    """Start ``crl-bench ARGS``; once :func:`progress` reaches ``target``, wait ``delay`` s and kill -9
    its main process. True if it was killed, False if it finished first (then it must exit 0)."""
    p = start(args, log)
    end = time.monotonic() + timeout
    while p.poll() is None and progress(out) < target:
        if time.monotonic() > end:
            kill_session(p.pid)
            raise AssertionError(f"crl-bench {' '.join(args)} did not reach progress {target} in {timeout} s\n"
                                 f"{tail(log)}")
        time.sleep(0.02)
    if p.poll() is None:
        time.sleep(delay)
    if p.poll() is not None:
        assert p.returncode == 0, f"crl-bench {' '.join(args)} exited {p.returncode}\n{tail(log)}"
        return False
    os.kill(p.pid, signal.SIGKILL)
    p.wait()
    left = wait_orphans_gone(p.pid)
    assert not left, f"processes {left} outlived the killed crl-bench by 60 s (orphaned env workers)"
    return True


# ------------------------------------------------------------------------------- what a run leaves
def timing_column(name: str) -> bool:
    """Wall-clock columns of ``metrics.csv`` (they differ between any two runs)."""
    return name == "fps" or name.endswith("_s")


def metric_rows(path: Path) -> list[dict]:
    with open(path, newline="") as f:
        return [{k: v for k, v in r.items() if not timing_column(k)} for r in csv.DictReader(f)]


def cell_result(path: Path) -> dict:
    """A ``cell.json`` without its wall time, its encoder path from the run directory's ``pretrain/`` on."""
    data = {k: v for k, v in json.loads(path.read_text()).items() if k != "wall_s"}
    enc = data.get("encoder_dir")
    if enc and "/pretrain/" in enc:
        data["encoder_dir"] = enc[enc.rindex("/pretrain/") + 1:]
    return data


def sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def finished_files(out: Path) -> dict[str, tuple[int, str]]:
    """(mtime, sha256) of every finished cell's and encoder's files: a resumed run must not redo them."""
    files = {}
    for done in list(out.rglob("cell.json")) + list(out.rglob("encoder/manifest.json")):
        for p in sorted(done.parent.iterdir()):
            if p.is_file() and not p.name.startswith("."):
                files[str(p.relative_to(out))] = (p.stat().st_mtime_ns, sha(p))
    return files


def check_files_load(out: Path) -> int:
    """Every checkpoint, policy, encoder, cell result and episode log under ``out`` loads; returns how many."""
    from crl_bench.checkpoint import load_encoder, load_state
    from crl_bench.files import load_json, load_jsonl

    n = 0
    for p in list(out.rglob("state.safetensors")) + list(out.rglob("policy.safetensors")):
        load_state(p)
        n += 1
    for p in out.rglob("manifest.json"):
        load_encoder(p.parent)
        n += 1
    for p in out.rglob("cell.json"):
        load_json(p, "-")
        n += 1
    for p in out.rglob("episodes.jsonl"):
        load_jsonl(p, "-", required=("episode_id",))
        n += 1
    return n


@dataclass
class Comparison:
    """How a run directory compares with the uninterrupted reference's."""

    lost: list[str] = field(default_factory=list)
    """Files the reference has and the run lacks (cells, encoders, tables): must stay empty."""
    extra: list[str] = field(default_factory=list)
    """Cells or encoders the run has and the reference does not."""
    bad_rows: list[str] = field(default_factory=list)
    """``metrics.csv`` files whose (update, frames) rows are not the reference's, once each, in order."""
    differ: list[str] = field(default_factory=list)
    """Files whose content differs from the reference's (timing columns and wall_s excepted)."""


def compare(out: Path, ref: Path) -> Comparison:
    """Compare ``out`` with ``ref``: cells, encoders, metrics rows, tables, byte for byte where it counts."""
    c = Comparison()
    kinds = ("cell.json", "manifest.json", "metrics.csv", "episodes.jsonl", "policy.safetensors",
             "encoder.safetensors", "state.safetensors")
    ours = {str(p.relative_to(out)) for k in kinds for p in out.rglob(k)}
    theirs = {str(p.relative_to(ref)) for k in kinds for p in ref.rglob(k)}
    c.lost = sorted(theirs - ours) + [t for t in TABLES if (ref / t).exists() and not (out / t).exists()]
    c.extra = sorted(ours - theirs)
    for rel in sorted(ours & theirs):
        a, b = out / rel, ref / rel
        if a.name == "metrics.csv":
            ra, rb = metric_rows(a), metric_rows(b)
            if [(r["update"], r["frames"]) for r in ra] != [(r["update"], r["frames"]) for r in rb]:
                c.bad_rows.append(rel)
            elif ra != rb:
                c.differ.append(rel)
        elif a.name == "cell.json":
            if cell_result(a) != cell_result(b):
                c.differ.append(rel)
        elif a.read_bytes() != b.read_bytes():
            c.differ.append(rel)
    c.differ += [t for t in TABLES if (out / t).exists() and (ref / t).exists()
                 and (out / t).read_bytes() != (ref / t).read_bytes()]
    return c


@dataclass
class Trial:
    """One fault-injection trial: launches of the same command, the kills among them, what came of it."""

    kills: int = 0
    launches: int = 0
    points: list[tuple[int, float]] = field(default_factory=list)
    files_loaded: int = 0
    comparison: Comparison | None = None

    @property
    def resumes(self) -> int:
        """Launches after a kill (each the same command as the first)."""
        return self.launches - 1


def anywhere(rng: np.random.Generator, now: int, final: int) -> tuple[int, float]:
    """A kill point anywhere from the run's progress now to its end, then up to 0.5 s."""
    return int(rng.integers(now, final + 1)), float(rng.uniform(0.0, 0.5))


def early(rng: np.random.Generator, now: int, final: int) -> tuple[int, float]:
    """A kill point that leaves the run work to do (at least two more progress steps), then up to 0.2 s."""
    return int(rng.integers(now, max(now + 1, final - 1))), float(rng.uniform(0.0, 0.2))


def kill_trial(args: list[str], out: Path, ref: Path, rng: np.random.Generator, kills: int = 1,
               draw=anywhere, timeout: float = 900) -> Trial:
    """Launch ``crl-bench ARGS`` (writing ``out``), kill -9 it ``kills`` times at points ``draw(rng,
    progress now, final progress)`` (:func:`kill_at`), each time checking that every file on disk loads
    and that finished cells are not redone by the next launch, then let the same command run to its
    end; compare with ``ref``."""
    log = out.parent / f"{out.name}.log"
    trial = Trial()
    final = progress(ref)
    finished_at_kill: dict = {}
    ended = False
    for _ in range(kills):
        now = progress(out)
        target, delay = draw(rng, now, final)
        trial.launches += 1
        if not kill_at(args, out, log, target, delay, timeout):
            ended = True
            break
        trial.kills += 1
        trial.points.append((target, round(delay, 3)))
        trial.files_loaded += check_files_load(out)
        finished_at_kill.update(finished_files(out))
    if not ended:
        trial.launches += 1
        run_cli(args, log, timeout)
    now = finished_files(out)
    redone = sorted(k for k, v in finished_at_kill.items() if now.get(k) != v)
    assert not redone, f"finished files were redone or changed by the resumed run: {redone}"
    trial.files_loaded += check_files_load(out)
    trial.comparison = compare(out, ref)
    return trial
