"""Preallocated time-major rollout storage for recurrent PPO (habitat-baselines' layout).

Conventions (those of :mod:`crl_bench.rl.ppo_math`): tensors are ``(T, N, ...)`` for T steps of N
envs. Row ``t`` holds the *inputs* of step ``t`` (``obs[t]``, ``prev_actions[t]``,
``episode_starts[t]``) and what came of it (``actions[t]``, ``log_probs[t]``, ``values[t]``,
``rewards[t]``, ``dones[t]``: the episode ended after step t, ``truncated[t]``: by the time limit,
``bootstrap_values[t]``: ``V`` of the final pre-reset observation where truncated, else 0).
The inputs of step ``T`` (the first step of the next rollout) are kept as ``next_obs``,
``next_prev_actions``, ``next_episode_starts`` and ``next_state``; ``state0`` is the recurrent
state before step 0. Recurrent states are tuples of tensors shaped ``(num_layers, N, hidden)``
(the ``(h, c)`` of :class:`crl_bench.models.policy.ActorCritic`).

A collection loop::

    storage.reset(obs0)                      # once, with the envs' first observations
    for update in range(num_updates):
        for t in range(T):
            obs, state, prev_a, starts = storage.step_inputs()
            a, logp, v, new_state = policy.act(obs, state, prev_a, starts)
            obs, r, term, trunc, info = envs.step(a)
            storage.insert(obs, new_state, a, logp, v, r, term | trunc, trunc, boot)
        next_v = policy.get_value(*storage.step_inputs())
        adv, ret = storage.compute_gae(next_v, gamma, lam)
        for epoch ...:
            for mb in storage.recurrent_minibatches(adv, ret, num_minibatches): ...
        storage.after_update()

Minibatches split the *envs*, never time, so each holds whole ``(T, B_mb)`` sequences together
with the matching slice of ``state0`` and the LSTM is re-run exactly as during collection.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping, Sequence

import torch

from crl_bench.rl.ppo_math import compute_gae

__all__ = ["ObsSpec", "RolloutStorage", "obs_spec_from_batch"]

#: Observation spec: key -> (per-env shape, dtype), e.g. ``{"rgb": ((128, 128, 3), torch.uint8)}``.
ObsSpec = Mapping[str, tuple[Sequence[int], torch.dtype]]


def obs_spec_from_batch(obs: Mapping[str, torch.Tensor]) -> dict[str, tuple[tuple[int, ...], torch.dtype]]:
    """The :data:`ObsSpec` of a batched observation dict (drops the leading env dimension)."""
    return {k: (tuple(v.shape[1:]), v.dtype) for k, v in obs.items()}


class RolloutStorage:
    """A rollout of ``num_steps`` steps of ``num_envs`` envs, preallocated on ``device``.

    Args:
        num_steps: T, steps per rollout.
        num_envs: N, parallel envs.
        obs_spec: key -> (per-env shape, dtype) of every observation to store.
        hidden_size: recurrent hidden size.
        num_layers: recurrent layers (the state tensors are ``(num_layers, N, hidden_size)``).
        num_state_tensors: tensors in a recurrent state (2 for an LSTM's ``(h, c)``, 1 for a GRU).
        device: where every tensor lives; inserted tensors are moved there.

    Attributes (all ``(T, N)`` unless noted): ``obs`` (dict of ``(T, N, *shape)``), ``actions``
    (int64), ``log_probs``, ``values``, ``rewards``, ``bootstrap_values`` (float32), ``dones``,
    ``truncated``, ``episode_starts`` (bool), ``prev_actions`` (int64), ``state0`` (tuple of
    ``(num_layers, N, hidden)``), ``next_obs`` / ``next_prev_actions`` / ``next_episode_starts`` /
    ``next_state`` (step ``T``'s inputs), and ``step``, the number of steps inserted so far.
    """

    def __init__(
        self,
        num_steps: int,
        num_envs: int,
        obs_spec: ObsSpec,
        hidden_size: int = 512,
        num_layers: int = 1,
        num_state_tensors: int = 2,
        device: torch.device | str = "cpu",
    ):
        if num_steps < 1 or num_envs < 1:
            raise ValueError(f"num_steps and num_envs must be >= 1; got {num_steps}, {num_envs}")
        self.num_steps, self.num_envs = int(num_steps), int(num_envs)
        self.device = torch.device(device)
        self.obs_spec = {k: (tuple(int(s) for s in shape), dtype) for k, (shape, dtype) in obs_spec.items()}
        t1, n, dev = self.num_steps + 1, self.num_envs, self.device
        # Rows 0..T-1 are the steps; row T holds the inputs of the next rollout's first step.
        self._obs = {
            k: torch.zeros((t1, n, *shape), dtype=dtype, device=dev) for k, (shape, dtype) in self.obs_spec.items()
        }
        self._prev_actions = torch.zeros((t1, n), dtype=torch.int64, device=dev)
        self._episode_starts = torch.ones((t1, n), dtype=torch.bool, device=dev)
        t = self.num_steps
        self.actions = torch.zeros((t, n), dtype=torch.int64, device=dev)
        self.log_probs = torch.zeros((t, n), dtype=torch.float32, device=dev)
        self.values = torch.zeros((t, n), dtype=torch.float32, device=dev)
        self.rewards = torch.zeros((t, n), dtype=torch.float32, device=dev)
        self.bootstrap_values = torch.zeros((t, n), dtype=torch.float32, device=dev)
        self.dones = torch.zeros((t, n), dtype=torch.bool, device=dev)
        self.truncated = torch.zeros((t, n), dtype=torch.bool, device=dev)
        state_shape = (int(num_layers), n, int(hidden_size))
        self.state0: tuple[torch.Tensor, ...] = tuple(
            torch.zeros(state_shape, device=dev) for _ in range(int(num_state_tensors))
        )
        self._state: tuple[torch.Tensor, ...] = tuple(s.clone() for s in self.state0)
        self.step = 0

    # ------------------------------------------------------------------ views

    @property
    def obs(self) -> dict[str, torch.Tensor]:
        """Observations of steps ``0..T-1``: dict of ``(T, N, *shape)`` views."""
        return {k: v[: self.num_steps] for k, v in self._obs.items()}

    @property
    def arrived_obs(self) -> dict[str, torch.Tensor]:
        """Observations returned by steps ``0..T-1`` (rows 1..T: after an auto-reset, the new
        episode's first observation): dict of ``(T, N, *shape)`` views."""
        return {k: v[1: self.num_steps + 1] for k, v in self._obs.items()}

    @property
    def prev_actions(self) -> torch.Tensor:
        """``(T, N)`` previous action fed to step t (meaningless where ``episode_starts``)."""
        return self._prev_actions[: self.num_steps]

    @property
    def episode_starts(self) -> torch.Tensor:
        """``(T, N)`` bool: ``obs[t]`` is the first observation of an episode."""
        return self._episode_starts[: self.num_steps]

    @property
    def next_obs(self) -> dict[str, torch.Tensor]:
        """Observation after the last step (``(N, *shape)`` each), for bootstrapping."""
        return {k: v[self.num_steps] for k, v in self._obs.items()}

    @property
    def next_prev_actions(self) -> torch.Tensor:
        """``(N,)`` the last step's actions."""
        return self._prev_actions[self.num_steps]

    @property
    def next_episode_starts(self) -> torch.Tensor:
        """``(N,)`` bool, the last step ended its episode."""
        return self._episode_starts[self.num_steps]

    @property
    def next_state(self) -> tuple[torch.Tensor, ...]:
        """Recurrent state after the last inserted step (the current state)."""
        return self._state

    def step_inputs(self) -> tuple[dict[str, torch.Tensor], tuple[torch.Tensor, ...], torch.Tensor, torch.Tensor]:
        """``(obs, state, prev_actions, episode_starts)`` of the current step ``self.step``.

        After ``T`` inserts these are step ``T``'s inputs, i.e. those for the bootstrap value.
        """
        s = self.step
        return {k: v[s] for k, v in self._obs.items()}, self._state, self._prev_actions[s], self._episode_starts[s]

    # ---------------------------------------------------------------- writing

    def _put_obs(self, row: int, obs: Mapping[str, torch.Tensor]) -> None:
        missing = set(self._obs) - set(obs)
        if missing:
            raise ValueError(f"observation is missing keys {sorted(missing)} of the storage's obs_spec")
        for k, buf in self._obs.items():
            buf[row].copy_(torch.as_tensor(obs[k]).reshape(buf.shape[1:]))

    def _put_state(self, state: Sequence[torch.Tensor]) -> tuple[torch.Tensor, ...]:
        if len(state) != len(self._state):
            raise ValueError(f"recurrent state must have {len(self._state)} tensors; got {len(state)}")
        for s, ref in zip(state, self._state):
            if tuple(s.shape) != tuple(ref.shape):
                raise ValueError(f"recurrent state tensors must be {tuple(ref.shape)}; got {tuple(s.shape)}")
        return tuple(s.detach().to(self.device, torch.float32).clone() for s in state)

    def reset(
        self,
        obs: Mapping[str, torch.Tensor],
        state: Sequence[torch.Tensor] | None = None,
        prev_actions: torch.Tensor | None = None,
        episode_starts: torch.Tensor | None = None,
    ) -> None:
        """Start from scratch: ``obs`` (dict of ``(N, ...)``) is step 0's observation.

        ``state`` defaults to zeros, ``prev_actions`` to 0 and ``episode_starts`` to all True (the
        policy then ignores the state and previous action anyway).
        """
        self.step = 0
        self._put_obs(0, obs)
        self._state = self._put_state(state) if state is not None else tuple(torch.zeros_like(s) for s in self._state)
        self.state0 = tuple(s.clone() for s in self._state)
        self._prev_actions[0] = 0 if prev_actions is None else torch.as_tensor(prev_actions).to(self.device)
        self._episode_starts[0] = True if episode_starts is None else torch.as_tensor(episode_starts).to(self.device)

    def insert(
        self,
        next_obs: Mapping[str, torch.Tensor],
        next_state: Sequence[torch.Tensor],
        actions: torch.Tensor,
        log_probs: torch.Tensor,
        values: torch.Tensor,
        rewards: torch.Tensor,
        dones: torch.Tensor,
        truncated: torch.Tensor | None = None,
        bootstrap_values: torch.Tensor | None = None,
    ) -> None:
        """Record step ``self.step`` (all ``(N,)``) and the inputs of the step after it.

        Args:
            next_obs: observations returned by ``env.step`` (``(N, ...)``; after an auto-reset,
                the new episode's first observation).
            next_state: the policy's state after this step (from ``act``).
            actions, log_probs, values: from ``act`` on this step's inputs.
            rewards: the envs' rewards.
            dones: the episode ended after this step (terminated or truncated).
            truncated: the end was a time limit (``None``: none were). Implies ``dones``.
            bootstrap_values: ``V`` of the final observation where ``truncated`` (other entries
                are ignored and stored as 0).

        Raises:
            RuntimeError: the rollout is already full (call :meth:`after_update`).
        """
        t = self.step
        if t >= self.num_steps:
            raise RuntimeError(f"RolloutStorage is full ({self.num_steps} steps); call after_update() first")
        dev, n = self.device, self.num_envs

        def col(x, dtype):
            return torch.as_tensor(x).detach().to(dev, dtype).reshape(n)

        trunc = torch.zeros(n, dtype=torch.bool, device=dev) if truncated is None else col(truncated, torch.bool)
        done = col(dones, torch.bool) | trunc
        self.actions[t] = col(actions, torch.int64)
        self.log_probs[t] = col(log_probs, torch.float32)
        self.values[t] = col(values, torch.float32)
        self.rewards[t] = col(rewards, torch.float32)
        self.dones[t] = done
        self.truncated[t] = trunc
        if bootstrap_values is None:
            if bool(trunc.any()):
                raise ValueError("truncated steps need bootstrap_values (the final observations' values)")
            self.bootstrap_values[t] = 0.0
        else:
            boot = col(bootstrap_values, torch.float32)
            self.bootstrap_values[t] = torch.where(trunc, boot, torch.zeros_like(boot))
        self._put_obs(t + 1, next_obs)
        self._prev_actions[t + 1] = self.actions[t]
        self._episode_starts[t + 1] = done
        self._state = self._put_state(next_state)
        self.step = t + 1

    def after_update(self) -> None:
        """Carry the current step's inputs (obs, previous action, start flag, state) to row 0."""
        s = self.step
        for buf in self._obs.values():
            buf[0].copy_(buf[s])
        self._prev_actions[0] = self._prev_actions[s].clone()
        self._episode_starts[0] = self._episode_starts[s].clone()
        self.state0 = tuple(x.clone() for x in self._state)
        self.step = 0

    # --------------------------------------------------------------- reading

    def _check_full(self) -> None:
        if self.step != self.num_steps:
            raise RuntimeError(f"rollout incomplete: {self.step} of {self.num_steps} steps inserted")

    def compute_gae(self, next_value: torch.Tensor, gamma: float, lam: float) -> tuple[torch.Tensor, torch.Tensor]:
        """``(advantages, returns)`` ``(T, N)`` from :func:`crl_bench.rl.ppo_math.compute_gae`.

        ``next_value``: ``(N,)`` ``V`` of the step-``T`` inputs (``policy.get_value(*step_inputs())``).
        """
        self._check_full()
        return compute_gae(
            self.rewards,
            self.values,
            self.dones,
            self.truncated,
            self.bootstrap_values,
            torch.as_tensor(next_value).to(self.device, torch.float32).reshape(self.num_envs),
            gamma,
            lam,
        )

    def recurrent_minibatches(
        self,
        advantages: torch.Tensor,
        returns: torch.Tensor,
        num_minibatches: int,
        generator: torch.Generator | None = None,
    ) -> Iterator[dict]:
        """Yield ``num_minibatches`` minibatches over a random partition of the envs.

        Each dict holds whole sequences of ``B_mb`` envs (sizes differ by at most one):
        ``obs`` (dict of ``(T, B_mb, ...)``), ``state0`` (tuple of ``(L, B_mb, H)``),
        ``prev_actions``, ``episode_starts``, ``actions``, ``log_probs``, ``values``,
        ``advantages``, ``returns`` (``(T, B_mb)``) and ``env_indices`` (``(B_mb,)``).

        Raises:
            ValueError: ``num_minibatches`` is not in ``[1, num_envs]``, or bad shapes.
            RuntimeError: the rollout is not full.
        """
        self._check_full()
        if not 1 <= num_minibatches <= self.num_envs:
            raise ValueError(
                f"num_minibatches must be in [1, num_envs={self.num_envs}] (minibatches split envs); "
                f"got {num_minibatches}"
            )
        shape = (self.num_steps, self.num_envs)
        for name, x in (("advantages", advantages), ("returns", returns)):
            if tuple(x.shape) != shape:
                raise ValueError(f"{name} must be (T, N) = {shape}; got {tuple(x.shape)}")
        perm = torch.randperm(self.num_envs, generator=generator).to(self.device)
        obs = self.obs
        for idx in torch.tensor_split(perm, num_minibatches):
            yield {
                "obs": {k: v[:, idx] for k, v in obs.items()},
                "state0": tuple(s[:, idx] for s in self.state0),
                "prev_actions": self.prev_actions[:, idx],
                "episode_starts": self.episode_starts[:, idx],
                "actions": self.actions[:, idx],
                "log_probs": self.log_probs[:, idx],
                "values": self.values[:, idx],
                "advantages": advantages[:, idx],
                "returns": returns[:, idx],
                "env_indices": idx,
            }
