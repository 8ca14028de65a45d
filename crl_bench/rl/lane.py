"""The representation lane of the pretraining loop: the work that reads or trains the method's
representation model, run in submission order, inline or in one second thread.

The loop of :class:`crl_bench.rl.trainer.PPOTrainer` has two kinds of work. The *policy side*
steps the envs, acts and runs the PPO update; it never reads the representation model. The
*representation side* computes the intrinsic reward of the collected frames, the diagnostics'
reward columns and the representation update; all of it draws from the method's own random
generator. Submitted here in one fixed order, the representation side gives the same numbers
whether it runs inline (at once, in the caller's thread) or in a second thread beside the policy
side (``threaded=True``): a single worker thread runs the tasks first in, first out, and the caller
waits for a result only where the policy side needs it (the rewards before GAE, a checkpoint).
On a 2-core CPU the second thread puts the idle core to work while the first steps the envs.
"""

from __future__ import annotations

from collections.abc import Callable
from concurrent.futures import Future, ThreadPoolExecutor
from typing import Any


class Done:
    """A result computed inline, with a future's ``result()``."""

    def __init__(self, value: Any):
        self.value = value

    def result(self) -> Any:
        """The value (already computed)."""
        return self.value


class RepresentationLane:
    """Runs submitted tasks in order: at once (``threaded=False``) or in one worker thread."""

    def __init__(self, threaded: bool = False):
        self.threaded = threaded
        self._pool = ThreadPoolExecutor(1, thread_name_prefix="representation") if threaded else None

    def submit(self, fn: Callable, *args, **kwargs) -> Future | Done:
        """Queue ``fn(*args, **kwargs)`` behind every task submitted before; a future of its result.
        Arguments must not change before the task runs (pass copies of buffers the caller reuses)."""
        if self._pool is None:
            return Done(fn(*args, **kwargs))
        return self._pool.submit(fn, *args, **kwargs)

    def close(self) -> None:
        """Wait for the queued tasks and stop the thread."""
        if self._pool is not None:
            self._pool.shutdown(wait=True)
            self._pool = None
