"""benchmarks/loop_cpu.py's per-thread CPU accounting (Linux ``/proc``), on this test's own processes."""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parent.parent / "benchmarks" / "loop_cpu.py"
pytestmark = pytest.mark.skipif(not Path("/proc/self/task").exists(), reason="needs Linux /proc")


@pytest.fixture(scope="module")
def loop_cpu():
    spec = importlib.util.spec_from_file_location("loop_cpu", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _spin(seconds: float) -> None:
    end = time.thread_time() + seconds
    while time.thread_time() < end:
        pass


def test_a_busy_thread_and_a_child_process_are_counted(loop_cpu):
    child = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(30)"])
    try:
        before = loop_cpu.thread_cpu(os.getpid())
        _spin(0.5)
        after = loop_cpu.thread_cpu(os.getpid())
        assert child.pid in {pid for pid, _, _ in after}  # descendants are found
        me = next(k for k in after if k[:2] == (os.getpid(), threading.get_native_id()))
        assert after[me] - before.get(me, 0.0) >= 0.4  # 0.5 s spun, counted in clock ticks
    finally:
        child.kill()
        child.wait()
