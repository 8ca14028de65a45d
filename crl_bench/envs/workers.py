"""Env worker processes of the CPU path: what each worker builds, and a pool that replaces workers
that die or hang.

``physx_cpu`` holds one env per process, so :func:`crl_bench.envs.vector.make_vector_env` runs N
envs in N worker processes (gymnasium's ``AsyncVectorEnv``). A worker can die (killed, out of
memory, a crashed renderer) or stop answering. :class:`WorkerPool` waits at most ``timeout_s`` for
any answer; when a worker has died or timed out it kills every worker, starts a fresh set, resets
them (seeded apart from the first set) and tells its caller through :class:`WorkersRestarted`, so
:class:`~crl_bench.envs.vector.BatchedEnv` can end every episode in flight as truncated and the run
goes on. After ``max_restarts`` replacements the next failure raises :class:`EnvWorkerError`, a
named error that says which worker failed and how, never a hang. Building an env and resetting
(both load houses) may take longer than a step: they get ``max(timeout_s, SLOW_S)``; a worker still
building its env after that exits by itself (``faulthandler``'s watchdog), which the pool sees as a
death. All workers are replaced, not only the failed one, because gymnasium's ``AsyncVectorEnv``
has no public way to replace one of its processes.
"""

from __future__ import annotations

import faulthandler
import importlib
import multiprocessing
import os
import signal
import sys
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import torch
from gymnasium.vector import AsyncVectorEnv, AutoresetMode

from crl_bench.files import NamedError

__all__ = ["EnvWorkerError", "WorkerPool", "WorkersRestarted", "declared_spaces", "make_worker_env"]

FAILURES = (EOFError, BrokenPipeError, ConnectionError, multiprocessing.TimeoutError)
"""What a dead or silent worker looks like from the parent (a closed pipe, or no answer in time)."""
SLOW_S = 600.0
"""The least time building an env or a reset (house loads; minutes on a loaded 2-core machine) is given."""
RESEED = 1_000_003
"""The k-th fresh set of workers is reset with ``seed + k * RESEED`` (its episodes differ from the last set's)."""


class EnvWorkerError(NamedError, RuntimeError):
    """Env worker processes failed more often than the run allows; the message says which and how."""


class WorkersRestarted(Exception):
    """Raised by :meth:`WorkerPool.step` / :meth:`WorkerPool.call` after the pool replaced its workers.

    ``reason`` says what failed; ``obs`` / ``info`` are the fresh workers' reset (gymnasium batched).
    """

    def __init__(self, reason: str, obs: Any, info: dict):
        super().__init__(reason)
        self.reason, self.obs, self.info = reason, obs, info


def make_worker_env(env_id: str, env_kwargs: dict, lp_threads: int | None = None) -> gym.Env:
    """One unbatched numpy env of a worker process (top-level, so it pickles by reference).

    ``lp_threads``: lavapipe rasteriser threads of this worker (``LP_NUM_THREADS``, read when the
    renderer starts; a value already in the environment wins). With as many workers as cores,
    one thread each is ~20% faster than lavapipe's default of one per core (BENCHMARKS.md).

    Once the modules are imported, the worker moves every object it holds into the garbage
    collector's permanent generation (``gc.freeze``): ManiSkill runs a full ``gc.collect()`` each
    time a new house is loaded, and without hundreds of thousands of long-lived module objects to
    traverse it takes ~1 ms instead of ~0.1 s.
    """
    import gc

    if lp_threads is not None:
        os.environ.setdefault("LP_NUM_THREADS", str(int(lp_threads)))
    torch.set_num_threads(1)
    from mani_skill.utils.wrappers.gymnasium import CPUGymWrapper

    from crl_bench.registry import task_class

    task_class(env_id)  # registers the built-in tasks in a fresh process (a user's: _WorkerEnvFn imports its module)

    gc.freeze()  # the worker's own process: nothing imported so far is garbage
    return CPUGymWrapper(gym.make(env_id, num_envs=1, sim_backend="physx_cpu", **env_kwargs))


class _SpaceStub(gym.Env):
    """What the parent's ``AsyncVectorEnv`` builds instead of a real env: the task's declared spaces
    (:meth:`NavEnv.observation_space_for`), which gymnasium then checks against every worker's."""

    metadata = {"autoreset_mode": AutoresetMode.SAME_STEP}

    def __init__(self, observation_space: gym.Space, action_space: gym.Space):
        self.observation_space, self.action_space = observation_space, action_space


class _FailedEnv(_SpaceStub):
    """Stands in for a worker env whose creation raised: re-raises on first use (the first reset).

    gymnasium's worker builds its env outside its error handling, so a failing constructor would
    reach the parent as a bare broken pipe; raised from a command, it comes back with its message.
    """

    def __init__(self, exc: BaseException, observation_space: gym.Space, action_space: gym.Space):
        super().__init__(observation_space, action_space)
        self.exc = exc

    def reset(self, *args, **kwargs):
        raise self.exc

    def step(self, *args, **kwargs):
        raise self.exc

    def get_wrapper_attr(self, name: str):
        raise self.exc

    def close(self):
        pass


class _WorkerEnvFn:
    """Picklable env factory: the real env in a worker, a :class:`_SpaceStub` in the parent.

    ``AsyncVectorEnv`` calls its first factory in the parent to learn the spaces; building a real
    env there would cost seconds and a renderer, so the stub declares them.
    """

    def __init__(self, env_id: str, env_kwargs: dict, lp_threads: int | None = None,
                 build_timeout_s: float | None = None):
        from crl_bench.registry import task_class

        self.env_id, self.env_kwargs, self.parent_pid = env_id, env_kwargs, os.getpid()
        self.lp_threads, self.build_timeout_s = lp_threads, build_timeout_s
        self.task_module = task_class(env_id).__module__  # imported in the worker: registers a user's task too

    def __call__(self) -> gym.Env:
        if os.getpid() == self.parent_pid:
            return _SpaceStub(*declared_spaces(self.env_id, self.env_kwargs))
        if self.build_timeout_s:  # a worker stuck building its env exits (the parent sees it die) instead of hanging
            faulthandler.dump_traceback_later(self.build_timeout_s, exit=True)
        try:
            importlib.import_module(self.task_module)
            return make_worker_env(self.env_id, self.env_kwargs, self.lp_threads)
        except Exception as exc:
            return _FailedEnv(exc, *declared_spaces(self.env_id, self.env_kwargs))
        finally:
            if self.build_timeout_s:
                faulthandler.cancel_dump_traceback_later()


def declared_spaces(env_id: str, env_kwargs: dict) -> tuple[gym.spaces.Dict, gym.spaces.Discrete]:
    """The unbatched observation and action spaces of an env, from its class (no env is built)."""
    import inspect

    from crl_bench.embodiment import ACTION_NAMES
    from crl_bench.envs.nav_base import NavEnv
    from crl_bench.registry import task_class

    cls = task_class(env_id)
    size = env_kwargs.get("image_size", inspect.signature(NavEnv.__init__).parameters["image_size"].default)
    return cls.observation_space_for(size, bool(env_kwargs.get("gps_compass", False))), \
        gym.spaces.Discrete(len(ACTION_NAMES))


def _exit_text(code: int | None) -> str:
    if code is None:
        return "is alive"
    if code < 0:
        try:
            return f"was killed by signal {signal.Signals(-code).name}"
        except ValueError:
            return f"was killed by signal {-code}"
    return f"exited with code {code}"


class WorkerPool:
    """gymnasium's ``AsyncVectorEnv`` (``SAME_STEP`` auto-reset) whose dead or hung workers are replaced.

    Args:
        env_fns: one picklable env factory per worker (:class:`_WorkerEnvFn`).
        max_restarts: replacements of the workers allowed over the pool's life; the failure after
            the last one raises :class:`EnvWorkerError`.
        timeout_s: seconds a step or call may take (house loads included) before the workers count
            as hung (building and resets: at least ``SLOW_S``); None waits for ever (a dead worker
            is still noticed at once).
        seed: the seed the fresh workers are reset from (``seed + k * RESEED`` after the k-th restart;
            the last seeded :meth:`reset` replaces it).
    """

    def __init__(self, env_fns: list[Callable[[], gym.Env]], max_restarts: int = 0, timeout_s: float | None = None,
                 seed: int = 0):
        if isinstance(max_restarts, bool) or not isinstance(max_restarts, int) or max_restarts < 0:
            raise ValueError(f"worker_restarts must be an int >= 0, got {max_restarts!r}")
        if timeout_s is not None and not timeout_s > 0:
            raise ValueError(f"worker_timeout_s must be a number of seconds > 0, got {timeout_s!r}")
        self.env_fns, self.max_restarts, self.timeout_s, self.seed = list(env_fns), max_restarts, timeout_s, seed
        self.restarts = 0
        """Times the workers were replaced so far."""
        self.vec: AsyncVectorEnv | None = None
        self.vec = self._start()
        self.num_envs = self.vec.num_envs
        self.metadata = dict(self.vec.metadata)
        self.single_observation_space = self.vec.single_observation_space
        self.single_action_space = self.vec.single_action_space

    # ------------------------------------------------------------------ the workers
    def _start(self) -> AsyncVectorEnv:
        """A fresh set of workers (a worker that dies while starting counts as a failure)."""
        while True:
            try:
                return AsyncVectorEnv(self.env_fns, shared_memory=False, context="forkserver",
                                      autoreset_mode=AutoresetMode.SAME_STEP)
            except FAILURES as e:
                self._failed(f"an env worker died while starting ({type(e).__name__})")

    @property
    def slow_timeout_s(self) -> float | None:
        """Seconds building an env or a reset may take: ``max(timeout_s, SLOW_S)`` (None: for ever)."""
        return None if self.timeout_s is None else max(self.timeout_s, SLOW_S)

    def pids(self) -> list[int]:
        """The process ids of the current workers."""
        return [p.pid for p in self.vec.processes] if self.vec is not None else []

    def _diagnose(self, e: BaseException, what: str) -> str:
        procs = self.vec.processes if self.vec is not None else []
        if not isinstance(e, multiprocessing.TimeoutError):  # a closed pipe: its worker is dead or dying
            for p in procs:
                p.join(2.0 / len(procs))  # the forkserver reports its exit code when it has reaped it
        dead = [f"env worker {i} (pid {p.pid}) {_exit_text(p.exitcode)}" for i, p in enumerate(procs)
                if not p.is_alive()]
        if dead:
            return "; ".join(dead) + f" during {what}"
        if isinstance(e, multiprocessing.TimeoutError):
            return f"the env workers did not answer {what} within worker_timeout_s={self.timeout_s:g} s"
        return f"an env worker's pipe broke during {what} ({type(e).__name__}: {e})"

    def _kill_all(self) -> None:
        """Kill every worker (SIGKILL: a stopped or hung process goes too) and close the pipes."""
        vec, self.vec = self.vec, None
        if vec is None:
            return
        for p in vec.processes:
            if p.is_alive():
                p.kill()
        for p in vec.processes:
            p.join(10)
        for pipe in vec.parent_pipes:
            if pipe is not None:
                pipe.close()
        vec.closed = True  # nothing left for AsyncVectorEnv.close/__del__ to wait on

    def _failed(self, reason: str) -> None:
        """Kill the workers after a failure; raise :class:`EnvWorkerError` once no restart is left."""
        self._kill_all()
        if self.restarts >= self.max_restarts:
            raise EnvWorkerError(
                f"{reason}; the env workers were already restarted {self.restarts} time(s), the most "
                f"worker_restarts={self.max_restarts} allows, so the run stops: run the same command again "
                "(pretraining: with --resume) to continue from its last checkpoint; allow more restarts with "
                "--worker-restarts N (crl-bench run: --pretrain.worker-restarts N, --downstream.worker-restarts N)")
        self.restarts += 1
        print(f"crl-bench: {reason}; restarting the {len(self.env_fns)} env workers (restart {self.restarts} of "
              f"at most {self.max_restarts}); the episodes in flight end truncated", file=sys.stderr, flush=True)

    def _restart(self, reason: str) -> tuple[Any, dict]:
        """Replace the workers after ``reason`` and reset them; returns the fresh reset."""
        self._failed(reason)
        while True:
            self.vec = self._start()
            try:
                self.vec.reset_async(seed=self.seed + RESEED * self.restarts)
                return self.vec.reset_wait(timeout=self.slow_timeout_s)
            except FAILURES as e:
                self._failed(self._diagnose(e, "the reset after a restart"))

    # ------------------------------------------------------------------ the vector env interface
    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[Any, dict]:
        """Reset every worker (env i seeded ``seed + i``); a failure restarts the workers and resets them."""
        if seed is not None:
            self.seed = int(seed)
        try:
            self.vec.reset_async(seed=seed, options=options)
            return self.vec.reset_wait(timeout=self.slow_timeout_s)
        except FAILURES as e:
            return self._restart(self._diagnose(e, "reset"))

    def step(self, actions) -> tuple:
        """Step every worker; raises :class:`WorkersRestarted` after replacing failed workers."""
        try:
            self.vec.step_async(actions)
            return self.vec.step_wait(timeout=self.timeout_s)
        except FAILURES as e:
            reason = self._diagnose(e, "a step")
            raise WorkersRestarted(reason, *self._restart(reason)) from None

    def call(self, name: str, *args, **kwargs) -> tuple:
        """Call a method of (or read an attribute of) every worker's env; :class:`WorkersRestarted`
        after replacing failed workers."""
        try:
            self.vec.call_async(name, *args, **kwargs)
            return self.vec.call_wait(timeout=self.timeout_s)
        except FAILURES as e:
            reason = self._diagnose(e, f"call({name!r})")
            raise WorkersRestarted(reason, *self._restart(reason)) from None

    def set_attr(self, name: str, values: list) -> None:
        """Set an attribute of every worker's env, one value each; :class:`WorkersRestarted` after
        replacing failed workers."""
        try:
            self.vec.set_attr(name, values)
        except FAILURES as e:
            reason = self._diagnose(e, f"set_attr({name!r})")
            raise WorkersRestarted(reason, *self._restart(reason)) from None

    def close(self, timeout_s: float = 30.0) -> None:
        """Close the workers: ask each to close its env, wait at most ``timeout_s``, kill what is left."""
        vec = self.vec
        if vec is None:
            return
        try:
            if all(p.is_alive() for p in vec.processes):
                for pipe in vec.parent_pipes:
                    pipe.send(("close", None))
                for pipe in vec.parent_pipes:
                    if pipe.poll(timeout_s):
                        pipe.recv()
        except (*FAILURES, OSError, AttributeError):
            pass
        finally:
            self._kill_all()
