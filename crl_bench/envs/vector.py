"""Batched crl-bench envs with one interface on CPU (worker processes) and GPU (one batched env).

``make_vector_env("pointnav", 8)`` returns a :class:`BatchedEnv`, a gymnasium ``VectorEnv`` with
``SAME_STEP`` auto-reset whose observations are dicts of batched torch tensors: ``step``
auto-resets finished envs *in the same step* and reports the finished episodes in ``info`` the
gymnasium way (a ``_key`` mask beside each entry that only some envs have) with ManiSkill's
``record_metrics`` names::

    obs, info = env.reset(seed=0)
    obs, reward, terminated, truncated, info = env.step(actions)   # actions: (N,) int
    info["_final_obs"]           # (N,) bool: the env finished an episode this step (terminated | truncated)
    info["final_obs"]            # dict of (N, ...): the last observation where done (obs elsewhere)
    info["final_info"]           # dict of (N,): the task info of that last step (``_final_info`` mask)
    info["episode"]              # dict of (N,) float32, valid where ``info["_episode"]``: return,
                                 # episode_len, and the task's metrics (success, spl, softspl,
                                 # distance_to_goal, the coverage: those the task has)
    info["elapsed_steps"], ...   # the current (post-reset) per-env info of the task
    info["done_mask"]            # the same mask as ``_final_obs`` (kept for readability)

Backends:

- ``cpu``: ``physx_cpu`` holds one env per process, so N envs run in N worker processes
  (``gymnasium.vector.AsyncVectorEnv``, ``forkserver``, same-step auto-reset), each a 1-env
  ManiSkill env behind ManiSkill's ``CPUGymWrapper`` with torch limited to one thread (more threads
  slow the lavapipe renderer down). ``num_envs == 1`` runs in-process on the ``maniskill`` path.
- ``gpu``: one ManiSkill env with ``num_envs=N`` on ``physx_cuda`` behind ManiSkill's
  ``ManiSkillVectorEnv`` (auto-reset, terminations honoured); tensors stay on the GPU.

Houses on the GPU path: the N sub-scenes are one scene, so a partial reset (some envs done) cannot
load new houses, and once episodes fall out of step no reset is ever full. The GPU path therefore
rotates houses itself: every ``rotate_every`` steps (default: the schedule's period,
:meth:`~crl_bench.envs.schedule.EpisodeSchedule.rotation_period`) it resets all envs into new houses,
reporting every episode in flight as truncated (``final_obs``/``final_info`` as for any finished
episode). CPU workers change houses on their own resets and never rotate.

Dead workers (CPU path, :mod:`crl_bench.envs.workers`): when a worker process dies or does not answer
within ``worker_timeout_s``, every worker is replaced and reset, and the step returns the fresh
episodes' first observations with every episode in flight truncated (``final_obs``/``final_info``:
the last observation and info seen; ``info["workers_restarted"]`` True); the action of that step is
not played. After ``worker_restarts`` replacements the next failure raises
:class:`~crl_bench.envs.workers.EnvWorkerError`.

Resuming: :meth:`BatchedEnv.get_resume_state` returns everything the next steps depend on (each
env's state, episode and episode schedule, and the episode counters here) and
:meth:`BatchedEnv.set_resume_state` puts it back, so a checkpointed run continues exactly as if it
had not stopped (``crl_bench.rl.resume``).
"""

from __future__ import annotations

import os
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import batch_space

from crl_bench.envs.finals import (
    _batch_results,
    _batched_info,
    _clone,
    _obs_to_torch,
    gymnasium_finals,
    maniskill_finals,
)
from crl_bench.envs.workers import (  # noqa: F401  (make_worker_env, declared_spaces: re-exported)
    SLOW_S,
    EnvWorkerError,
    WorkerPool,
    WorkersRestarted,
    _WorkerEnvFn,
    declared_spaces,
    make_worker_env,
)
from crl_bench.metrics import COVERAGE_METRICS, GOAL_METRICS
from crl_bench.registry import task_id

__all__ = ["BACKENDS", "BatchedEnv", "EnvWorkerError", "gymnasium_finals", "make_vector_env",
           "make_worker_env", "maniskill_finals"]

BACKENDS = ("auto", "cpu", "gpu")
"""Valid ``backend`` arguments of :func:`make_vector_env`."""

EPISODE_METRICS = GOAL_METRICS + COVERAGE_METRICS
"""Task metrics copied into ``info["episode"]`` when a task provides them."""

_RESERVED_KWARGS = ("num_envs", "sim_backend")


# ---------------------------------------------------------------------------- the batched env
class BatchedEnv(gym.vector.VectorEnv):
    """N crl-bench envs as one gymnasium ``VectorEnv`` of batched tensors (see the module docstring).

    Built by :func:`make_vector_env`; ``vec`` is a gymnasium vector env with ``SAME_STEP``
    auto-reset over numpy envs (``kind="gymnasium"``) or a ``ManiSkillVectorEnv`` (``kind="maniskill"``).
    """

    def __init__(self, vec, kind: str, task: str, device: torch.device | str = "cpu", rotate_every: int | None = None):
        if kind not in ("gymnasium", "maniskill"):
            raise ValueError(f"unknown kind {kind!r}; valid: 'gymnasium', 'maniskill'")
        if rotate_every is not None and (kind != "maniskill" or rotate_every < 1):
            raise ValueError(f"rotate_every needs the maniskill kind and an int >= 1, got {rotate_every!r} ({kind})")
        self.rotate_every = rotate_every
        """Steps between forced full resets into new houses (the GPU path; None: never)."""
        self._since_rotation = 0
        self._vec, self._kind, self.task = vec, kind, task
        self.metadata = {**getattr(vec, "metadata", {}), "autoreset_mode": AutoresetMode.SAME_STEP}
        self.num_envs: int = vec.num_envs
        self.device = torch.device(device)
        self.single_observation_space: gym.spaces.Dict = vec.single_observation_space
        self.single_action_space: gym.spaces.Space = vec.single_action_space
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._returns = torch.zeros(self.num_envs, device=self.device)
        self._lengths = torch.zeros(self.num_envs, dtype=torch.long, device=self.device)
        self._metric_keys: tuple[str, ...] | None = None
        self._last: tuple[dict, dict] | None = None  # the last observation and info returned (finals of a restart)
        self._restarted: WorkersRestarted | None = None  # workers replaced outside step(): the next step reports it

    @property
    def worker_restarts(self) -> int:
        """Times the worker processes were replaced (:mod:`crl_bench.envs.workers`; 0 in-process)."""
        return getattr(self._vec, "restarts", 0)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Reset every env (env i seeded ``seed + i``); returns ``(obs, info)``, batched."""
        if self._kind == "gymnasium":
            obs, info = self._vec.reset(seed=seed, options=options)
            obs = _obs_to_torch(obs)
        else:
            seeds = None if seed is None else [int(seed) + i for i in range(self.num_envs)]
            obs, info = self._vec.reset(seed=seeds, options=options or {})
            obs = _clone(obs)
        self._metric_keys = tuple(k for k in EPISODE_METRICS if k in info)
        self._returns.zero_()
        self._lengths.zero_()
        self._since_rotation = 0
        self._restarted = None
        out = _batched_info(info, self.num_envs, self.device)
        self._last = (obs, out)
        return obs, out

    def _check_actions(self, actions) -> torch.Tensor:
        a = torch.as_tensor(actions)
        if tuple(a.shape) != (self.num_envs,):
            raise ValueError(f"actions must have shape ({self.num_envs},), got {tuple(a.shape)}")
        if a.dtype.is_floating_point or a.dtype.is_complex or a.dtype == torch.bool:
            raise ValueError(f"actions must be integers, got dtype {a.dtype}")
        n = getattr(self.single_action_space, "n", None)
        if n is not None and bool(((a < 0) | (a >= int(n))).any()):
            raise ValueError(f"actions must be in [0, {int(n) - 1}], got {a.tolist()}")
        return a.long()

    def step(self, actions):
        """Step every env with ``actions`` (N,) int; finished envs are reset in the same step.

        Returns ``(obs, reward (N,) float32, terminated (N,) bool, truncated (N,) bool, info)``;
        ``info`` holds ``final_obs``, ``final_info``, ``episode`` with their ``_`` masks, ``done_mask``
        and the current per-env task info (see the module docstring).
        """
        if self._metric_keys is None:
            raise RuntimeError("call reset() before step()")
        a = self._check_actions(actions)
        if self._restarted is not None:
            return self._after_restart()
        if self._kind == "gymnasium":
            try:
                obs, reward, term, trunc, info = self._vec.step(a.numpy())
            except WorkersRestarted as r:
                self._restarted = r
                return self._after_restart()
            obs = _obs_to_torch(obs)
        else:
            obs, reward, term, trunc, info = self._vec.step(a.to(self.device))
            obs = _clone(obs)  # on GPU, rgb can be a view of the camera buffer the next render overwrites
        reward = torch.as_tensor(reward, device=self.device).reshape(self.num_envs).float()
        term = torch.as_tensor(term, device=self.device).reshape(self.num_envs).bool()
        trunc = torch.as_tensor(trunc, device=self.device).reshape(self.num_envs).bool()
        done = term | trunc
        finals = gymnasium_finals if self._kind == "gymnasium" else maniskill_finals
        final_obs, final_info = finals(info, obs, done)
        self._since_rotation += 1
        if self.rotate_every is not None and self._since_rotation >= self.rotate_every:
            obs, info, trunc, done, final_info = self._rotate(obs, info, final_info, term, trunc, done)
        out = _batched_info(info, self.num_envs, self.device)
        self._last = (obs, dict(out))
        out.update(final_obs=final_obs, _final_obs=done, final_info=final_info, _final_info=done, done_mask=done,
                   episode=self._episode_metrics(reward, done, final_info), _episode=done)
        return obs, reward, term, trunc, out

    def _after_restart(self):
        """The step in which the workers were replaced: the fresh episodes' first observations, every
        episode in flight truncated with the last observation and info seen as its finals."""
        r, self._restarted = self._restarted, None
        n, dev = self.num_envs, self.device
        obs = _obs_to_torch(r.obs)
        last_obs, last_info = self._last
        done = torch.ones(n, dtype=torch.bool, device=dev)
        term = torch.zeros(n, dtype=torch.bool, device=dev)
        reward = torch.zeros(n, device=dev)
        out = _batched_info(r.info, n, dev)
        self._last = (obs, dict(out))
        out.update(final_obs=_clone(last_obs), _final_obs=done, final_info=last_info, _final_info=done, done_mask=done,
                   episode=self._episode_metrics(reward, done, last_info, stepped=False), _episode=done,
                   workers_restarted=done.clone())
        return obs, reward, term, done.clone(), out

    def _rotate(self, obs, info, final_info, term, trunc, done):
        """Reset every env into new houses; episodes in flight end truncated, their finals being
        the current observation (already in ``final_obs`` where not done) and info."""
        current = _batched_info(info, self.num_envs, self.device)
        merged = {k: torch.where(done.reshape(-1, *[1] * (v.ndim - 1)), final_info[k].to(v.device).reshape(v.shape), v)
                  if k in final_info else v for k, v in current.items()}
        obs, info = self._vec.reset(options={"new_houses": True})
        self._since_rotation = 0
        trunc = trunc | ~term
        return _clone(obs), info, trunc, term | trunc, merged

    def _episode_metrics(self, reward, done, final_info, stepped: bool = True) -> dict[str, torch.Tensor]:
        self._returns += reward
        self._lengths += int(stepped)
        episode = {}
        for k in self._metric_keys:
            v = torch.zeros(self.num_envs, device=self.device)
            if k in final_info:
                v[done] = final_info[k].to(self.device).reshape(self.num_envs)[done].float()
            episode[k] = v
        episode["episode_len"] = self._lengths.float()
        episode["return"] = self._returns.clone()
        self._returns[done] = 0.0
        self._lengths[done] = 0
        return episode

    def call(self, name: str, *args, **kwargs) -> Any:
        """Call method ``name`` (or read an attribute) of the unwrapped envs; results batched.

        Tensors and arrays of the per-process envs are concatenated along dim 0 (each is a 1-env
        batch), numbers are stacked into a tensor, anything else comes back as a list.
        """
        if self._kind == "maniskill":
            attr = getattr(self._vec.unwrapped, name)
            return attr(*args, **kwargs) if callable(attr) else attr
        try:
            return _batch_results(self._vec.call(name, *args, **kwargs))
        except WorkersRestarted as r:  # the next step reports the restart; ask the fresh workers
            self._restarted = r
            return _batch_results(self._vec.call(name, *args, **kwargs))

    def get_resume_state(self) -> dict | None:
        """Everything the next steps depend on, to resume a run exactly where it stopped: each env's
        :meth:`~crl_bench.envs.state.StateMixin.get_resume_state` and this batch's episode counters
        (None where the envs cannot give theirs, e.g. a fake env, or workers were just replaced)."""
        if self._restarted is not None or self._last is None:
            return None
        try:
            envs = (list(self._vec.call("get_resume_state")) if self._kind == "gymnasium"
                    else [self._vec.unwrapped.get_resume_state()])
        except AttributeError:
            return None
        except WorkersRestarted as r:  # the next step reports it
            self._restarted = r
            return None
        return {"envs": envs, "returns": self._returns.cpu().clone(), "lengths": self._lengths.cpu().clone(),
                "since_rotation": self._since_rotation, "kind": self._kind, "num_envs": self.num_envs}

    def set_resume_state(self, state: dict) -> dict[str, torch.Tensor]:
        """Restore :meth:`get_resume_state` (the houses are loaded again where needed); returns the
        observation the envs render there. ValueError if it is another batch's state."""
        if state.get("kind") != self._kind or int(state.get("num_envs", -1)) != self.num_envs:
            raise ValueError(f"the saved env state is of {state.get('num_envs')} {state.get('kind')} env(s), these are "
                             f"{self.num_envs} {self._kind} env(s)")
        restarts = getattr(self._vec, "restarts", 0)
        if self._kind == "gymnasium":
            try:
                self._vec.set_attr("pending_resume_state", list(state["envs"]))
            except WorkersRestarted as r:  # fresh workers, not the saved state: the next step reports it
                self._restarted = r
                return _obs_to_torch(r.obs)
            obs, info = self._vec.reset(options={"resume": True})  # a failure here: a fresh (reseeded) reset
            obs = _obs_to_torch(obs)
        else:
            self._vec.unwrapped.pending_resume_state = state["envs"][0]
            obs, info = self._vec.reset(options={"resume": True})
            obs = _clone(obs)
        if self._kind == "gymnasium" and getattr(self._vec, "restarts", 0) != restarts:  # fresh workers, reset
            self._last = (obs, _batched_info(info, self.num_envs, self.device))
            self._restarted = WorkersRestarted("the env workers were replaced while resuming", obs, info)
            return obs  # not the saved state: the next step reports the restart
        self._returns.copy_(torch.as_tensor(state["returns"]).to(self._returns))
        self._lengths.copy_(torch.as_tensor(state["lengths"]).to(self._lengths))
        self._since_rotation = int(state["since_rotation"])
        self._restarted = None
        self._last = (obs, _batched_info(info, self.num_envs, self.device))
        return obs

    def render_seconds(self) -> float:
        """Seconds the envs have spent rendering so far, averaged over worker processes (they render
        in parallel, so this is the wall time rendering took); 0 for envs that do not count it."""
        try:
            t = self.call("render_seconds")
        except AttributeError:
            return 0.0
        if isinstance(t, (int, float, torch.Tensor)):
            return float(torch.as_tensor(t, dtype=torch.float64).mean())
        return 0.0

    def close_extras(self, **kwargs) -> None:
        """Close the envs and worker processes (``close()``, idempotent, calls this once)."""
        self._vec.close()

    def __enter__(self) -> BatchedEnv:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"BatchedEnv(task={self.task!r}, num_envs={self.num_envs}, kind={self._kind!r}, device={self.device})"


# ---------------------------------------------------------------------------- factory
def make_vector_env(task: str, num_envs: int, seed: int = 0, backend: str = "auto", split: str | None = None,
                    rotate_every: int | None = None, worker_restarts: int = 0, worker_timeout_s: float | None = None,
                    **env_kwargs) -> BatchedEnv:
    """Make ``num_envs`` envs of ``task`` (short name or gym id) as one :class:`BatchedEnv`.

    Args:
        task: ``explore``, ``pointnav``, ``objectnav``, ``imagenav`` or a registered gym id.
        num_envs: number of parallel envs (>= 1).
        seed: the envs are reset once with env i seeded ``seed + i``; call ``reset`` to reseed.
        backend: ``cpu`` (worker processes; in-process for one env), ``gpu`` (one ``physx_cuda``
            env) or ``auto`` (``gpu`` when CUDA is available).
        split: the episode set (or, with ``episodes="random"``, scene split) passed to the task (its
            default when None).
        rotate_every: steps between forced house rotations (module doc); default: the schedule's
            period on the GPU path with more than one env, never otherwise.
        worker_restarts, worker_timeout_s: the CPU path's worker processes: times they may be
            replaced after one dies or hangs, and seconds to wait for an answer (None: for ever;
            :class:`~crl_bench.envs.workers.WorkerPool`). Unused in-process.
        **env_kwargs: passed to ``gym.make`` of each env (``image_size``, ``episodes``,
            ``max_episode_steps``, ...); ``num_envs`` and ``sim_backend`` are set here.
    """
    if backend not in BACKENDS:
        raise ValueError(f"unknown backend {backend!r}; valid backends: {', '.join(BACKENDS)}")
    if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
        raise ValueError(f"num_envs must be an int >= 1, got {num_envs!r}")
    num_envs = int(num_envs)
    bad = [k for k in _RESERVED_KWARGS if k in env_kwargs]
    if bad:
        raise ValueError(f"{', '.join(bad)} are set by make_vector_env (use num_envs= and backend=)")
    env_id = task_id(task)
    if split is not None:
        env_kwargs["split"] = split
    if backend == "auto":
        backend = "gpu" if torch.cuda.is_available() else "cpu"
    if backend == "gpu" and not torch.cuda.is_available():
        raise RuntimeError("backend='gpu' needs CUDA (torch.cuda.is_available() is False); use backend='cpu'")

    if backend == "cpu" and num_envs > 1:
        if rotate_every is not None:
            raise ValueError("rotate_every is for the GPU path (one env of many sub-scenes); CPU workers change "
                             "houses on their own resets")
        lp_threads = max(1, (os.cpu_count() or 1) // num_envs)  # the cores shared among the workers
        build_s = None if worker_timeout_s is None else max(worker_timeout_s, SLOW_S)
        fns = [_WorkerEnvFn(env_id, dict(env_kwargs), lp_threads, build_s) for _ in range(num_envs)]
        vec = WorkerPool(fns, max_restarts=worker_restarts, timeout_s=worker_timeout_s, seed=seed)
        env = BatchedEnv(vec, "gymnasium", env_id, "cpu")
    else:
        from mani_skill.vector.wrappers.gymnasium import ManiSkillVectorEnv

        sim = "physx_cuda" if backend == "gpu" else "physx_cpu"
        base = gym.make(env_id, num_envs=num_envs, sim_backend=sim, **env_kwargs)
        vec = ManiSkillVectorEnv(base, auto_reset=True, ignore_terminations=False, record_metrics=False)
        if rotate_every is None and backend == "gpu" and num_envs > 1:
            rotate_every = base.unwrapped.schedule.rotation_period(env_kwargs.get("max_episode_steps") or 500)
        env = BatchedEnv(vec, "maniskill", env_id, vec.device, rotate_every=rotate_every)
    try:
        env.reset(seed=seed)  # a worker env that failed to build raises its error here
    except BaseException:
        env.close()
        raise
    return env
