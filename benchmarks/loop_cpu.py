"""Where the CPU of the whole pretraining loop goes: per thread, per update (Linux ``/proc``).

Runs ``crl-bench pretrain`` (the user's command) and, once ``--warmup`` updates are logged (after
the start-up and the held-out frames' first render), reads the CPU time of every thread of the learner process and of
its descendants (the env workers, their lavapipe threads) over a ``--window`` of seconds. The
frames done in the window come from the run's own ``metrics.csv`` (its median frames/s), so each
thread's CPU is also given per update. The sum over threads, divided by the machine's cores and
the window, is how busy the loop keeps the machine; ``core-s per update`` bounds the loop's rate
whatever the overlap: ``frames/s <= cores * frames per update / (core-s per update)``.

Example (the `small` crl loop, one torch thread, as in BENCHMARKS.md section 12e)::

    OMP_NUM_THREADS=1 python benchmarks/loop_cpu.py --method crl --json runs/bench/loop_cpu.json
"""

from __future__ import annotations

import argparse
import csv
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import publish, stamp  # noqa: E402
from pretrain_ab import pretrain_command  # noqa: E402

REPO = Path(__file__).resolve().parent.parent
TICK = os.sysconf("SC_CLK_TCK")


def descendants(pid: int) -> list[int]:
    """``pid`` and every process below it."""
    out, todo = [], [pid]
    while todo:
        p = todo.pop()
        out.append(p)
        try:
            kids = Path(f"/proc/{p}/task/{p}/children").read_text().split()
        except OSError:
            kids = []
        todo += [int(k) for k in kids]
    return out


def thread_cpu(pid: int) -> dict[tuple[int, int, str], float]:
    """CPU seconds (user + system) of every thread of ``pid`` and its descendants: {(pid, tid, name): s}."""
    cpu = {}
    for p in descendants(pid):
        for task in Path(f"/proc/{p}/task").glob("*"):  # nothing once the process is gone
            try:
                stat = (task / "stat").read_text()
            except OSError:
                continue
            name = stat[stat.index("(") + 1: stat.rindex(")")]
            fields = stat[stat.rindex(")") + 2:].split()
            cpu[(p, int(task.name), name)] = (int(fields[11]) + int(fields[12])) / TICK
    return cpu


def _updates_done(out: Path) -> int:
    try:
        return max(0, len((out / "metrics.csv").read_text().splitlines()) - 1)
    except OSError:
        return 0


def measure(method: str, profile: str, frames: int, warmup: int, window: float) -> dict:
    """One run; the per-thread CPU over the window and the run's median frames/s."""
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "run"
        cmd = pretrain_command(str(REPO), method, profile, 0, out, frames)
        proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        while _updates_done(out) < warmup and proc.poll() is None:  # start-up (the held-out frames) done
            time.sleep(0.5)
        a, t0 = thread_cpu(proc.pid), time.perf_counter()
        time.sleep(window)
        b, t1 = thread_cpu(proc.pid), time.perf_counter()
        _, err = proc.communicate()
        if proc.returncode != 0:
            raise RuntimeError(f"{' '.join(cmd)} failed:\n{err[-3000:]}")
        rows = list(csv.DictReader(open(out / "metrics.csv")))
    fps = statistics.median(float(r["fps"]) for r in rows[2:] or rows)
    frames_per_update = int(rows[0]["frames"])
    updates = fps * (t1 - t0) / frames_per_update
    threads = sorted(((k, b[k] - a.get(k, 0.0)) for k in b), key=lambda kv: -kv[1])
    threads = [{"pid": p, "tid": t, "name": n, "cpu_s": s, "per_update_s": s / updates}
               for (p, t, n), s in threads if s > 0.05]
    learner = proc.pid
    total = sum(t["cpu_s"] for t in threads)
    return {"window_s": t1 - t0, "median_fps": fps, "frames_per_update": frames_per_update,
            "updates_in_window": updates, "threads": threads, "total_cpu_s": total,
            "learner_cpu_per_update_s": sum(t["per_update_s"] for t in threads if t["pid"] == learner),
            "workers_cpu_per_update_s": sum(t["per_update_s"] for t in threads if t["pid"] != learner),
            "busy_share": total / (os.cpu_count() or 1) / (t1 - t0), "learner_pid": learner}


def format_report(d: dict) -> str:
    """Markdown: one row per thread, then the totals and the bound they give."""
    cores = os.cpu_count() or 1
    per_update = d["total_cpu_s"] / d["updates_in_window"]
    lines = [f"`{d['profile']}` loop, method {d['method']}: {d['window_s']:.0f} s window, median "
             f"{d['median_fps']:.1f} frames/s ({d['updates_in_window']:.1f} updates); {d['date']}, "
             f"loadavg {d['loadavg']}", "", "| process | thread | CPU s | CPU s per update |", "|---|---|---:|---:|"]
    for t in d["threads"]:
        who = "learner" if t["pid"] == d["learner_pid"] else f"child {t['pid']}"
        lines.append(f"| {who} | {t['name']} ({t['tid']}) | {t['cpu_s']:.1f} | {t['per_update_s']:.2f} |")
    lines += ["", f"Per update: learner {d['learner_cpu_per_update_s']:.2f} core-s, env workers "
              f"{d['workers_cpu_per_update_s']:.2f}, together {per_update:.2f}; the {cores} cores "
              f"{100 * d['busy_share']:.0f}% busy; bound at 100% busy: "
              f"{cores * d['frames_per_update'] / per_update:.0f} frames/s."]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--method", default="crl")
    p.add_argument("--profile", default="small")
    p.add_argument("--frames", type=int, default=12288, help="the run's frame budget (long enough to cover the window)")
    p.add_argument("--warmup", type=int, default=3, help="updates logged before the window opens")
    p.add_argument("--window", type=float, default=30.0, help="seconds of CPU accounting")
    p.add_argument("--json", type=Path, default=None)
    args = p.parse_args(argv)
    res = measure(args.method, args.profile, args.frames, args.warmup, args.window)
    data = {**stamp(), "method": args.method, "profile": args.profile, **res}
    return publish(data, format_report(data), args.json)


if __name__ == "__main__":
    main()
