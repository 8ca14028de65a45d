"""The complete state of a navigation env as a dict of batched tensors, and as one flat vector.

ManiSkill's default state is the physics state of actors and articulations; a crl-bench agent is
kinematic and its episode counters live outside the simulator, so the state here is what a step
reads and writes: the agent (pose, path length, STOP, the last collision), ManiSkill's step counter
(its time limit), the episode's coverage masks (:data:`crl_bench.envs.coverage.STATE_KEYS`), the
start and previous goal distances, the house and the fixed episode played (``house_index``;
``episode_index``, -1 for a random episode) and the task's goal tensors (``TASK_STATE``). After
``set_state_dict(get_state_dict())`` the next step is identical.
For resuming a run, :meth:`StateMixin.get_resume_state` adds what the state leaves out: the episodes
being played (a random episode's goal included) and the episode schedule (its rng and counters);
``reset(options={"resume": True})`` restores :attr:`~StateMixin.pending_resume_state`, after which
the env steps, resets and draws its next episodes exactly as the saved one would have.
``reset(options={"reset_to_env_states": {"env_states": s}})`` restores ``s`` instead of drawing an
episode, loading the state's houses first if they differ (a full reset); ``set_state_dict`` alone
may switch an env to another fixed episode of its loaded house. A random episode of a goal task
(no fixed index) restores only in the episode it was saved from (its goal is not in the state).
"""

from __future__ import annotations

import dataclasses

import torch

from crl_bench.envs.coverage import STATE_KEYS as COVERAGE_KEYS
from crl_bench.envs.episodes import Episode

AGENT_KEYS = ("position", "heading", "pitch", "path_length", "called_stop", "last_collision")
"""Fields of :class:`crl_bench.embodiment.AgentState` in the state."""
EPISODE_KEYS = ("elapsed_steps", *COVERAGE_KEYS, "start_distance", "prev_distance", "start_pose", "house_index",
                "episode_index")
"""The episode's counters in the state (the coverage masks are the env's ``coverage``'s)."""


class StateMixin:
    """``get_state_dict``/``set_state_dict``/``get_state``/``set_state`` of :class:`NavEnv`."""

    TASK_STATE: tuple[str, ...] = ()
    """Names of the task's per-env goal tensors (attributes of the env) included in the state."""
    pending_resume_state: dict | None = None
    """A :meth:`get_resume_state` that ``reset(options={"resume": True})`` restores (then cleared);
    set as an attribute so each worker of a vector env gets its own (``set_attr``)."""

    def get_resume_state(self) -> dict:
        """Everything the env's next steps and episodes depend on: :meth:`get_state_dict` (on the
        CPU), the episodes being played and the episode schedule's rng and counters. Picklable and
        storable by :func:`crl_bench.checkpoint.save_state`."""
        return {"state": {k: v.cpu() for k, v in self.get_state_dict().items()},
                "episodes": [dataclasses.asdict(e) for e in self.current_episodes],
                "schedule": self.schedule.state_dict()}

    def _reset_to_resume_state(self, base_reset, options: dict):
        """``reset(options={"resume": True})``: load the saved houses (a full reset where they differ),
        start the saved episodes, then restore the saved state and schedule (``base_reset``: ManiSkill's reset)."""
        snap, self.pending_resume_state = self.pending_resume_state, None
        if not isinstance(snap, dict) or not {"state", "episodes", "schedule"} <= set(snap):
            raise ValueError("reset(options={'resume': True}) restores pending_resume_state, which must be a "
                             f"get_resume_state() dict; got {type(snap).__name__}")
        episodes = [Episode.from_dict(e) for e in snap["episodes"]]
        if len(episodes) != self.num_envs:
            raise ValueError(f"the resume state holds {len(episodes)} env(s), this env has {self.num_envs}")
        houses = [ep.house_index for ep in episodes]
        if houses != self.loaded_houses:
            options["reconfigure"], self._pending_houses = True, houses
        self._chosen = dict(enumerate(episodes))
        _, info = base_reset(seed=None, options=options)
        self.set_state_dict(snap["state"])
        self.schedule.load_state_dict(snap["schedule"])
        info = {**self.get_info(), "reconfigure": info.get("reconfigure", False)}
        return self.get_obs(info), info

    def _episode_indices(self) -> torch.Tensor:
        fixed = self.fixed_episodes
        lookup = {id(e): k for k, e in enumerate(fixed)} if fixed is not None else {}
        return torch.tensor([lookup.get(id(e), -1) for e in self.current_episodes], device=self.device)

    def get_state_dict(self) -> dict[str, torch.Tensor]:
        """The env state: a dict of (N, ...) tensors (module doc)."""
        state = {k: getattr(self.agent_state, k).clone() for k in AGENT_KEYS}
        state.update(elapsed_steps=self._elapsed_steps.clone(),
                     **{k: getattr(self.coverage, k).clone() for k in COVERAGE_KEYS},
                     start_distance=self.start_distance.clone(), prev_distance=self.prev_distance.clone(),
                     start_pose=self.start_pose.clone(),
                     house_index=torch.tensor(self.loaded_houses, device=self.device),
                     episode_index=self._episode_indices())
        state.update({k: getattr(self, k).clone() for k in self.TASK_STATE})
        return state

    def set_state_dict(self, state: dict, env_idx=None) -> None:
        """Restore (a part of) a state from :meth:`get_state_dict` in all envs or ``env_idx``."""
        unknown = set(state) - set(AGENT_KEYS) - set(EPISODE_KEYS) - set(self.TASK_STATE)
        if unknown:
            raise ValueError(f"unknown state keys {sorted(unknown)}; a crl-bench state has "
                             f"{', '.join(AGENT_KEYS + EPISODE_KEYS + self.TASK_STATE)}")
        idx = (torch.arange(self.num_envs, device=self.device) if env_idx is None
               else torch.as_tensor(env_idx, device=self.device).reshape(-1).long())
        if "episode_index" in state:
            self._restore_episodes(idx.tolist(), torch.as_tensor(state["episode_index"]).reshape(-1).tolist())
        if "house_index" in state:
            houses = torch.as_tensor(state["house_index"]).reshape(-1).tolist()
            loaded = [self.loaded_houses[i] for i in idx.tolist()]
            if houses != loaded:
                raise ValueError(f"the state is in houses {houses}, the envs have {loaded} loaded; restore it with "
                                 "reset(options={'reset_to_env_states': {'env_states': state}}), which loads them")
        for k, v in state.items():
            if k in ("episode_index", "house_index"):
                continue
            owner = self.agent_state if k in AGENT_KEYS else self.coverage if k in COVERAGE_KEYS else self
            k = "_elapsed_steps" if k == "elapsed_steps" else k  # ManiSkill's step counter (its time limit)
            target = getattr(owner, k)
            value = torch.as_tensor(v, device=self.device).to(target.dtype).reshape(len(idx), *target.shape[1:])
            target = target.clone()
            target[idx] = value
            setattr(owner, k, target)
        self.coverage.invalidate()  # its masks may have changed
        self._update_camera()

    def _restore_episodes(self, env_idx: list[int], episode_index: list[int]) -> None:
        if len(episode_index) != len(env_idx):
            raise ValueError(f"episode_index has {len(episode_index)} entries for {len(env_idx)} envs")
        current = self._episode_indices().tolist()
        for i, k in zip(env_idx, episode_index):
            if k < 0 and self.current_episodes[i] is None and self.HAS_GOAL:
                raise ValueError("a random episode's state restores only in the episode it was saved from")
            if k < 0 or k == current[i]:
                continue  # a random episode, or the one being played: its goal field is loaded
            ep = self.fixed_episodes[k]
            if ep.house_index != self.loaded_houses[i]:
                raise ValueError(f"state of episode {k} is in house {ep.house_index}, env {i} has house "
                                 f"{self.loaded_houses[i]} loaded; reset(options={{'episode_index': {k}}}) first")
            self.current_episodes[i] = ep
            if self.HAS_GOAL:
                self._set_goal_field(i)

    def get_state(self) -> torch.Tensor:
        """The state as one (N, D) float tensor (keys in :meth:`get_state_dict` order)."""
        return torch.cat([v.reshape(self.num_envs, -1).float() for v in self.get_state_dict().values()], dim=1)

    def set_state(self, state, env_idx=None) -> None:
        """Restore a state vector from :meth:`get_state` (all envs, or ``env_idx``)."""
        self.set_state_dict(self.state_from_vector(state), env_idx)

    def state_from_vector(self, state) -> dict[str, torch.Tensor]:
        """The state dict of a state vector from :meth:`get_state` (laid out as this env's)."""
        state = torch.as_tensor(state, device=self.device, dtype=torch.float32)
        template = self.get_state_dict()
        width = sum(v[0].numel() for v in template.values())
        if state.ndim != 2 or state.shape[1] != width:
            raise ValueError(f"a state vector of this env is (N, {width}), got {tuple(state.shape)}")
        out, start = {}, 0
        for k, v in template.items():
            n = v[0].numel()
            out[k] = state[:, start:start + n].reshape(state.shape[0], *v.shape[1:])
            start += n
        for k in ("house_index", "episode_index"):
            out[k] = out[k].round().long().reshape(-1)
        return out

    def _houses_of_state(self, env_states) -> list[int] | None:
        """The houses a state to reset to is in (None when it does not say)."""
        state = env_states if isinstance(env_states, dict) else self.state_from_vector(env_states)
        return torch.as_tensor(state["house_index"]).reshape(-1).tolist() if "house_index" in state else None
