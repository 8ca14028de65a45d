"""Storage faults: a checkpoint write that fails half-way (a full disk) keeps the last good
checkpoint and gives a named error, and the same command then finishes the run exactly as an
uninterrupted one; a truncated or foreign checkpoint, manifest, policy, cell result, episode log or
metrics log found on resume gives a named error naming the file and the fix (no traceback).

The damaged runs are copies of the session's uninterrupted smoke sweep (``smoke_reference``), run
through the real CLI (``crl_bench.cli.main``, in-process).
"""

from __future__ import annotations

import csv
import errno
import json
import os
import shutil
from pathlib import Path

import pytest

from crl_bench import files
from crl_bench.checkpoint import CheckpointWriteError, load_state
from crl_bench.cli import main
from crl_bench.files import RunFileError
from crl_bench.rl import run_log
from crl_bench.rl.run_log import append_row, keep_rows_through

SEED0 = Path("cells", "crl", "objectnav", "seed0")
PRETRAIN = Path("pretrain", "crl-smoke")


class FullDisk:
    """A file whose writes stop half-way with ENOSPC (what a full disk does to a write)."""

    def __init__(self, f):
        self.f = f

    def write(self, data):
        self.f.write(data[: len(data) // 2])
        self.f.flush()
        raise OSError(errno.ENOSPC, "No space left on device")

    def __getattr__(self, name):
        return getattr(self.f, name)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.f.close()


def test_a_checkpoint_write_that_fails_half_way_keeps_the_last_good_one(smoke_reference, tmp_path, monkeypatch,
                                                                         capsys):
    monkeypatch.setenv("OMP_NUM_THREADS", "1")  # the reference's (subprocess) torch threads
    out = tmp_path / "pretrain"
    args = ["pretrain", "--method", "crl", "--profile", "smoke", "--out", str(out), "--resume"]
    real_fdopen, opened = os.fdopen, []

    def fdopen(fd, *a, **k):  # the second checkpoint's temp file (update 4 of 4) fills the disk
        f = real_fdopen(fd, *a, **k)
        if ".state.safetensors." in os.readlink(f"/proc/self/fd/{fd}"):
            opened.append(fd)
            if len(opened) == 2:
                return FullDisk(f)
        return f

    monkeypatch.setattr(files.os, "fdopen", fdopen)
    assert main(args) == 1
    err = capsys.readouterr().err
    ckpt = out / "checkpoint" / "state.safetensors"
    assert f"could not write the file {ckpt} (ENOSPC: No space left on device)" in err
    assert "the previous state.safetensors, if any, is unchanged: free disk space" in err and "Traceback" not in err
    assert load_state(ckpt)[1]["update"] == 2  # the last good checkpoint
    assert os.listdir(ckpt.parent) == ["state.safetensors"]  # the half-written temp file is gone
    assert not (out / "encoder").exists()
    monkeypatch.setattr(files.os, "fdopen", real_fdopen)

    assert main(args) == 0  # the same command: resumes from update 2
    rows = list(csv.DictReader(open(out / "metrics.csv")))
    assert [(r["update"], r["frames"]) for r in rows] == [("1", "16"), ("2", "32"), ("3", "48"), ("4", "64")]
    ref = smoke_reference / PRETRAIN
    for name in ("encoder/encoder.safetensors", "encoder/manifest.json", "checkpoint/state.safetensors"):
        assert (out / name).read_bytes() == (ref / name).read_bytes(), name


def test_a_full_disk_while_logging_metrics_is_a_named_error(tmp_path, monkeypatch):
    path = tmp_path / "metrics.csv"
    append_row(path, {"update": 1, "frames": 16})
    real_open = open
    monkeypatch.setattr(run_log, "open", lambda p, mode="r", **k: FullDisk(real_open(p, mode, **k))
                        if "a" in mode else real_open(p, mode, **k), raising=False)
    with pytest.raises(CheckpointWriteError, match=r"could not write the metrics log .*metrics.csv \(ENOSPC") as e:
        append_row(path, {"update": 2, "frames": 32})
    assert e.value.errno == errno.ENOSPC and e.value.path == path


def test_the_metrics_log_keeps_each_update_once_through_kills_and_partial_rows(tmp_path):
    path = tmp_path / "metrics.csv"
    path.write_text("update,frames,reward\n1,16,0.1\n2,32,0.2\n3,48,0.3\n2,32,0.25\n4,64\n5,80,0.5\n4")
    keep_rows_through(path, 4)  # resumed from update 4: 5 was after it, "4,64" and "4" were cut short
    rows = list(csv.reader(open(path)))
    assert rows == [["update", "frames", "reward"], ["1", "16", "0.1"], ["2", "32", "0.25"], ["3", "48", "0.3"]]
    keep_rows_through(path, 0)  # a fresh start
    assert path.read_text().splitlines() == ["update,frames,reward"]
    path.write_text("step,loss\n1,0.5\n")
    with pytest.raises(RunFileError, match=r"metrics.csv is not a crl-bench metrics log \(no 'update' column\)"):
        keep_rows_through(path, 1)


def _truncate(p: Path) -> None:
    p.write_bytes(p.read_bytes()[: len(p.read_bytes()) // 2])


def _unfinish(out: Path, *also: str) -> None:
    """Make cell seed0 unfinished (as if killed): no result, no episode log (and ``also``)."""
    for name in ("cell.json", "episodes.jsonl", *also):
        (out / SEED0 / name).unlink()


def _foreign_manifest(out: Path) -> None:
    (out / PRETRAIN / "encoder" / "manifest.json").write_text(json.dumps({"model": "resnet50", "epochs": 90}))
    _unfinish(out, "policy.safetensors", "checkpoint/state.safetensors")


def _foreign_episodes(out: Path) -> None:
    (out / SEED0 / "episodes.jsonl").write_text('{"step": 1, "reward": 0.5}\n')


def _foreign_metrics(out: Path) -> None:
    _unfinish(out, "policy.safetensors")
    (out / SEED0 / "metrics.csv").write_text("step,loss\n1,0.5\n")


SWEEP = ["run", "--method", "crl", "--task", "objectnav", "--profile", "smoke", "--seeds", "3"]
CASES = [  # (name, damage, command, the file the error must name, what it must say)
    ("truncated pretraining checkpoint", lambda o: (_truncate(o / PRETRAIN / "checkpoint" / "state.safetensors"),
                                                    shutil.rmtree(o / PRETRAIN / "encoder")),  # killed before export
     ["pretrain", "--method", "crl", "--profile", "smoke", "--resume"], PRETRAIN / "checkpoint" / "state.safetensors",
     "corrupt safetensors file"),
    ("truncated encoder manifest", lambda o: (_truncate(o / PRETRAIN / "encoder" / "manifest.json"),
                                              _unfinish(o, "policy.safetensors", "checkpoint/state.safetensors")),
     SWEEP, PRETRAIN / "encoder" / "manifest.json", "manifest is not valid JSON"),
    ("foreign encoder manifest", _foreign_manifest, SWEEP, PRETRAIN / "encoder" / "manifest.json",
     "missing manifest field 'architecture'"),
    ("truncated cell checkpoint", lambda o: (_unfinish(o, "policy.safetensors"),
                                             _truncate(o / SEED0 / "checkpoint" / "state.safetensors")),
     SWEEP, SEED0 / "checkpoint" / "state.safetensors", "--resume cannot continue from it"),
    ("truncated policy", lambda o: (_unfinish(o), _truncate(o / SEED0 / "policy.safetensors")),
     SWEEP, SEED0 / "policy.safetensors", "is not this cell's policy"),
    ("truncated cell result", lambda o: _truncate(o / SEED0 / "cell.json"), SWEEP, SEED0 / "cell.json",
     "is truncated or not a crl-bench file"),
    ("truncated episode log", lambda o: _truncate(o / SEED0 / "episodes.jsonl"), SWEEP, SEED0 / "episodes.jsonl",
     "is truncated or not JSON"),
    ("foreign episode log", _foreign_episodes, SWEEP, SEED0 / "episodes.jsonl",
     "line 1 is not a crl-bench record (no 'episode_id')"),
    ("foreign metrics log", _foreign_metrics, SWEEP, SEED0 / "metrics.csv", "is not a crl-bench metrics log"),
]


@pytest.mark.parametrize("name, damage, command, culprit, says", CASES, ids=[c[0] for c in CASES])
def test_a_damaged_file_found_on_resume_is_named(name, damage, command, culprit, says, smoke_reference, tmp_path,
                                                 capsys):
    out = tmp_path / "run"
    shutil.copytree(smoke_reference, out)
    damage(out)
    target = out / PRETRAIN if command[0] == "pretrain" else out
    assert main(command + ["--out", str(target)]) == 2
    err = " ".join(capsys.readouterr().err.split())
    assert str(out / culprit) in err, err
    assert says in err and "Traceback" not in err
    assert any(fix in err for fix in ("delete the", "--out", "move it away")), err  # and the fix
