"""The PPO math shared by every trainer: GAE, clipped losses, running statistics.

Everything here is a pure function or a tiny stateful helper over torch tensors, so it can be unit
tested on hand-computed numbers (``tests/rl/test_ppo_math.py``) and reused by the pretraining
methods (RND's observation statistics) and the downstream agents alike.

Conventions
-----------
* Rollout tensors are time-major, shape ``(T, N)``: T steps of N parallel environments.
* ``dones[t, i]`` is true when the episode of env ``i`` ended *after* step ``t`` (terminated or
  truncated); the observation that follows step ``t`` then belongs to a new episode.
* ``truncated[t, i]`` is true when that end came from the time limit rather than the task; such
  steps are bootstrapped from the value of the final (pre-reset) observation (docs/fidelity.md).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch

__all__ = [
    "compute_gae",
    "ppo_losses",
    "RunningMeanStd",
    "RewardForwardFilter",
    "DiscountedReturnNormalizer",
]


def _as_float(x: torch.Tensor | None, like: torch.Tensor) -> torch.Tensor:
    """``x`` as a float tensor on ``like``'s device and dtype; ``None`` becomes zeros."""
    if x is None:
        return torch.zeros_like(like)
    return torch.as_tensor(x, device=like.device).to(like.dtype)


def compute_gae(
    rewards: torch.Tensor,
    values: torch.Tensor,
    dones: torch.Tensor,
    truncated: torch.Tensor | None,
    bootstrap_values: torch.Tensor | None,
    next_value: torch.Tensor,
    gamma: float,
    lam: float,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Generalised advantage estimation with bootstrapping on time-limit truncation.

    Args:
        rewards: ``(T, N)`` reward received for the action at step ``t``.
        values: ``(T, N)`` critic value ``V(o_t)`` of the observation the action was taken from.
        dones: ``(T, N)`` bool/float, the episode ended after step ``t`` (terminated *or*
            truncated). A step with ``truncated[t]`` set is treated as done even if ``dones[t]``
            is not.
        truncated: ``(T, N)`` bool/float or ``None`` (no truncations): the end after step ``t``
            came from the time limit.
        bootstrap_values: ``(T, N)`` or ``None``: ``V(o_final)``, the value of the final
            observation of the truncated episode (before the reset). Read only where
            ``truncated`` is set; other entries may hold anything, NaN included.
        next_value: ``(N,)`` value of the observation after the last step ``T - 1`` (the first
            observation of the next rollout; if step ``T - 1`` was done it is ignored).
        gamma: discount factor.
        lam: GAE lambda (habitat's "tau").

    Returns:
        ``(advantages, returns)``, both ``(T, N)`` in ``values``' dtype, with
        ``returns = advantages + values`` (the critic's regression target).

    Exactly, with ``d_t = dones[t] or truncated[t]`` and ``V_T = next_value``::

        r'_t    = rewards[t] + gamma * bootstrap_values[t] * truncated[t]
        delta_t = r'_t + gamma * V_{t+1} * (1 - d_t) - V_t
        A_t     = delta_t + gamma * lam * (1 - d_t) * A_{t+1},      A_T = 0

    so a terminated step bootstraps from nothing, a truncated step from the final observation's
    value (the standard "partial episode bootstrapping"), and no advantage crosses an episode end.
    """
    if rewards.ndim != 2 or values.shape != rewards.shape or dones.shape != rewards.shape:
        raise ValueError(
            f"rewards, values, dones must all be (T, N); got {tuple(rewards.shape)}, "
            f"{tuple(values.shape)}, {tuple(dones.shape)}"
        )
    num_steps, num_envs = rewards.shape
    if tuple(next_value.shape) != (num_envs,):
        raise ValueError(f"next_value must be (N,) = ({num_envs},); got {tuple(next_value.shape)}")
    for name, x in (("truncated", truncated), ("bootstrap_values", bootstrap_values)):
        if x is not None and tuple(x.shape) != tuple(rewards.shape):
            raise ValueError(f"{name} must be (T, N) = {tuple(rewards.shape)}; got {tuple(x.shape)}")

    values = values.detach()
    rewards = _as_float(rewards.detach(), values)
    trunc = _as_float(truncated, values)
    ended = torch.maximum(_as_float(dones, values), trunc).clamp(0.0, 1.0)
    if bootstrap_values is not None:
        boot = _as_float(bootstrap_values.detach(), values)
        # torch.where so that garbage (NaN) in non-truncated entries cannot leak in via 0 * NaN.
        rewards = rewards + gamma * torch.where(trunc > 0, boot, torch.zeros_like(boot))
    elif truncated is not None and bool((trunc > 0).any()):
        raise ValueError("truncated steps present but bootstrap_values is None")

    advantages = torch.zeros_like(values)
    last_adv = torch.zeros(num_envs, dtype=values.dtype, device=values.device)
    next_v = _as_float(next_value.detach(), values[0])
    for t in reversed(range(num_steps)):
        not_done = 1.0 - ended[t]
        delta = rewards[t] + gamma * next_v * not_done - values[t]
        last_adv = delta + gamma * lam * not_done * last_adv
        advantages[t] = last_adv
        next_v = values[t]
    return advantages, advantages + values


def ppo_losses(
    new_logprob: torch.Tensor,
    old_logprob: torch.Tensor,
    advantages: torch.Tensor,
    new_values: torch.Tensor,
    old_values: torch.Tensor,
    returns: torch.Tensor,
    entropy: torch.Tensor,
    clip_coef: float,
    value_clip: bool,
    normalize_advantages: bool,
    value_clip_coef: float | None = None,
) -> dict[str, torch.Tensor]:
    """The clipped PPO surrogate, value loss and diagnostics over one minibatch (as cleanrl).

    All inputs are flat tensors of the same shape ``(B,)``. Only ``new_logprob``, ``new_values``
    and ``entropy`` carry gradients; the rest are treated as constants.

    * policy loss: ``mean(max(-A * ratio, -A * clip(ratio, 1 - c, 1 + c)))``, ratio =
      ``exp(new_logprob - old_logprob)``; with ``normalize_advantages`` A is first standardised
      over the minibatch (``(A - mean) / (std + 1e-8)``; skipped for a batch of one).
    * value loss: ``0.5 * mean((V - R)^2)``; with ``value_clip``
      ``0.5 * mean(max((V - R)^2, (V_old + clip(V - V_old, -c_v, c_v) - R)^2))`` where ``c_v`` is
      ``value_clip_coef`` (default: ``clip_coef``).
    * entropy: ``mean(entropy)`` (the caller subtracts ``ent_coef * entropy``).
    * approx_kl: ``mean((ratio - 1) - log ratio)`` (Schulman's low-variance estimator), detached.
    * clipfrac: fraction of samples with ``|ratio - 1| > clip_coef``, detached.

    Returns:
        dict with keys ``policy_loss``, ``value_loss``, ``entropy``, ``approx_kl``, ``clipfrac``
        (0-d tensors).
    """
    old_logprob = old_logprob.detach()
    advantages = advantages.detach()
    old_values = old_values.detach()
    returns = returns.detach()

    logratio = new_logprob - old_logprob
    ratio = logratio.exp()
    with torch.no_grad():
        approx_kl = ((ratio - 1.0) - logratio).mean()
        clipfrac = ((ratio - 1.0).abs() > clip_coef).float().mean()

    if normalize_advantages and advantages.numel() > 1:
        advantages = (advantages - advantages.mean()) / (advantages.std() + 1e-8)
    pg_loss1 = -advantages * ratio
    pg_loss2 = -advantages * torch.clamp(ratio, 1.0 - clip_coef, 1.0 + clip_coef)
    policy_loss = torch.max(pg_loss1, pg_loss2).mean()

    new_values = new_values.reshape(returns.shape)
    v_loss_unclipped = (new_values - returns) ** 2
    if value_clip:
        c_v = clip_coef if value_clip_coef is None else value_clip_coef
        v_clipped = old_values + torch.clamp(new_values - old_values, -c_v, c_v)
        v_loss_clipped = (v_clipped - returns) ** 2
        value_loss = 0.5 * torch.max(v_loss_unclipped, v_loss_clipped).mean()
    else:
        value_loss = 0.5 * v_loss_unclipped.mean()

    return {
        "policy_loss": policy_loss,
        "value_loss": value_loss,
        "entropy": entropy.mean(),
        "approx_kl": approx_kl,
        "clipfrac": clipfrac,
    }


class RunningMeanStd:
    """Running mean and (population) variance with the parallel (Chan et al.) batch update.

    Matches ``baselines.common.running_mean_std.RunningMeanStd`` (used by RND): initial mean 0,
    variance 1, count ``epsilon``, so the first batch dominates. Statistics are float64 torch
    tensors on ``device``; :meth:`update` and :meth:`normalize` accept torch tensors or numpy
    arrays whose trailing dimensions equal ``shape`` (leading dimensions are the batch).
    """

    def __init__(self, shape: Sequence[int] = (), epsilon: float = 1e-4, device: str | torch.device = "cpu"):
        self.shape = tuple(shape)
        self.device = torch.device(device)
        self.mean = torch.zeros(self.shape, dtype=torch.float64, device=self.device)
        self.var = torch.ones(self.shape, dtype=torch.float64, device=self.device)
        self.count = float(epsilon)

    def _batch(self, x: torch.Tensor | np.ndarray) -> torch.Tensor:
        x = torch.as_tensor(x).to(device=self.device, dtype=torch.float64)
        nd = len(self.shape)
        if tuple(x.shape[x.ndim - nd :]) != self.shape or x.ndim < nd:
            raise ValueError(f"expected (..., {', '.join(map(str, self.shape))}); got {tuple(x.shape)}")
        return x.reshape(-1, *self.shape)

    def update(self, x: torch.Tensor | np.ndarray) -> None:
        """Fold a batch ``x`` of shape ``(..., *shape)`` into the statistics."""
        x = self._batch(x)
        if x.shape[0] == 0:
            return
        self.update_from_moments(x.mean(0), x.var(0, unbiased=False), x.shape[0])

    def update_from_moments(
        self, batch_mean: torch.Tensor, batch_var: torch.Tensor, batch_count: int
    ) -> None:
        """Combine with a batch summarised by its mean, population variance and size."""
        batch_mean = torch.as_tensor(batch_mean, dtype=torch.float64, device=self.device)
        batch_var = torch.as_tensor(batch_var, dtype=torch.float64, device=self.device)
        delta = batch_mean - self.mean
        tot = self.count + batch_count
        m2 = self.var * self.count + batch_var * batch_count + delta.square() * self.count * batch_count / tot
        self.mean = self.mean + delta * batch_count / tot
        self.var = m2 / tot
        self.count = float(tot)

    @property
    def std(self) -> torch.Tensor:
        """``sqrt(var)`` (float64)."""
        return self.var.sqrt()

    def normalize(self, x, clip: float | None = None, eps: float = 1e-8):
        """``(x - mean) / sqrt(var + eps)``, optionally clipped to ``[-clip, clip]``.

        Returns the same kind (torch/numpy), dtype and device as ``x``.
        """
        is_np = isinstance(x, np.ndarray)
        xt = torch.as_tensor(x)
        mean = self.mean.to(device=xt.device, dtype=xt.dtype)
        var = self.var.to(device=xt.device, dtype=xt.dtype)
        out = (xt - mean) / torch.sqrt(var + eps)
        if clip is not None:
            out = out.clamp(-clip, clip)
        return out.numpy() if is_np else out

    def state_dict(self) -> dict:
        """Tensors and scalars only, so :func:`crl_bench.checkpoint.save_state` can store it."""
        return {"mean": self.mean.clone(), "var": self.var.clone(), "count": self.count}

    def load_state_dict(self, state: dict) -> None:
        """Restore from :meth:`state_dict`."""
        mean = torch.as_tensor(state["mean"], dtype=torch.float64, device=self.device)
        if tuple(mean.shape) != self.shape:
            raise ValueError(f"RunningMeanStd shape {self.shape} != stored {tuple(mean.shape)}")
        self.mean = mean.clone()
        self.var = torch.as_tensor(state["var"], dtype=torch.float64, device=self.device).clone()
        self.count = float(state["count"])


class RewardForwardFilter:
    """Per-env running discounted return ``R = gamma * R + r``, reset to 0 after episode ends.

    As ``RewardForwardFilter`` in openai/random-network-distillation, plus the reset at episode
    boundaries: the value returned for step ``t`` includes ``r_t``; if ``dones[t]`` is set the
    accumulator is zeroed *afterwards*, so step ``t + 1`` starts a new return.
    """

    def __init__(self, num_envs: int, gamma: float, device: str | torch.device = "cpu"):
        self.gamma = float(gamma)
        self.rewems = torch.zeros(num_envs, dtype=torch.float64, device=device)

    def update(self, rewards: torch.Tensor, dones: torch.Tensor | None = None) -> torch.Tensor:
        """Advance one step with ``rewards`` ``(N,)``; returns the discounted returns ``(N,)``."""
        r = torch.as_tensor(rewards).to(self.rewems.device, torch.float64)
        self.rewems = self.rewems * self.gamma + r
        out = self.rewems.clone()
        if dones is not None:
            d = torch.as_tensor(dones).to(self.rewems.device).bool()
            self.rewems = torch.where(d, torch.zeros_like(self.rewems), self.rewems)
        return out

    def state_dict(self) -> dict:
        """Tensors and scalars only."""
        return {"rewems": self.rewems.clone(), "gamma": self.gamma}

    def load_state_dict(self, state: dict) -> None:
        """Restore from :meth:`state_dict`."""
        self.rewems = torch.as_tensor(state["rewems"], dtype=torch.float64, device=self.rewems.device).clone()
        self.gamma = float(state["gamma"])


class DiscountedReturnNormalizer:
    """Divide intrinsic rewards by the running std of the discounted intrinsic return (RND, CRL).

    For each call with a rollout of rewards ``(T, N)`` (or one step ``(N,)``): the discounted
    returns ``R_t`` of every env are accumulated with :class:`RewardForwardFilter` (carried across
    calls, reset at episode ends), all ``T * N`` values update one :class:`RunningMeanStd`, and the
    rewards come back as ``r / sqrt(var + eps)`` (no mean subtraction), using the variance *after*
    this update, as in openai/random-network-distillation.
    """

    def __init__(
        self,
        num_envs: int,
        gamma: float = 0.99,
        eps: float = 1e-8,
        rms_epsilon: float = 1e-4,
        device: str | torch.device = "cpu",
    ):
        self.num_envs = int(num_envs)
        self.eps = float(eps)
        self.filter = RewardForwardFilter(num_envs, gamma, device=device)
        self.rms = RunningMeanStd((), epsilon=rms_epsilon, device=device)

    def __call__(self, rewards: torch.Tensor, dones: torch.Tensor | None = None) -> torch.Tensor:
        """Update the statistics with ``rewards`` (``(T, N)`` or ``(N,)``) and return them scaled.

        ``dones`` has the shape of ``rewards`` (``dones[t]``: the episode ended after step t).
        The output has ``rewards``' shape, dtype and device.
        """
        rewards = torch.as_tensor(rewards)
        single = rewards.ndim == 1
        r2 = rewards.unsqueeze(0) if single else rewards
        if r2.ndim != 2 or r2.shape[1] != self.num_envs:
            raise ValueError(
                f"rewards must be (T, {self.num_envs}) or ({self.num_envs},); got {tuple(rewards.shape)}"
            )
        d2 = None
        if dones is not None:
            dones = torch.as_tensor(dones)
            d2 = dones.unsqueeze(0) if single else dones
            if d2.shape != r2.shape:
                raise ValueError(f"dones shape {tuple(dones.shape)} != rewards shape {tuple(rewards.shape)}")
        returns = torch.stack(
            [self.filter.update(r2[t], None if d2 is None else d2[t]) for t in range(r2.shape[0])]
        )
        self.rms.update(returns.reshape(-1))
        scale = torch.sqrt(self.rms.var + self.eps).to(device=rewards.device, dtype=rewards.dtype)
        out = r2 / scale
        return out[0] if single else out

    normalize = __call__

    def state_dict(self) -> dict:
        """Tensors and scalars only."""
        return {"filter": self.filter.state_dict(), "rms": self.rms.state_dict(), "eps": self.eps}

    def load_state_dict(self, state: dict) -> None:
        """Restore from :meth:`state_dict`."""
        self.filter.load_state_dict(state["filter"])
        self.rms.load_state_dict(state["rms"])
        self.eps = float(state["eps"])


class IntrinsicRewardScaler:
    """Scale a rollout's raw intrinsic rewards ``(T, N)`` by one of three running statistics.

    ``stat`` (:attr:`crl_bench.profiles.PretrainConfig.reward_norm_stat`):

    - ``return_std``: :class:`DiscountedReturnNormalizer` step by step, ``r / std(R)`` with every
      step's discounted return ``R_t`` a sample (the paper via Burda et al.);
    - ``reward_std``: ``r / std(r)`` over all raw rewards seen (the paper's words taken literally);
    - ``rollout_return_var``: ``r / var(R)``, the variance of the discounted return with one sample
      per env per rollout, the return at the rollout's last step (the authors' code).

    The running statistics include the rollout being scaled.
    """

    def __init__(self, num_envs: int, gamma: float = 0.99, stat: str = "return_std", eps: float = 1e-8):
        if stat not in ("return_std", "reward_std", "rollout_return_var"):
            raise ValueError(f"unknown reward normalisation {stat!r}; valid: return_std, reward_std, "
                             "rollout_return_var")
        self.stat, self.eps = stat, float(eps)
        self.returns = DiscountedReturnNormalizer(num_envs, gamma=gamma, eps=eps)
        self.filter = RewardForwardFilter(num_envs, gamma)
        self.rms = RunningMeanStd(())

    def __call__(self, raw: torch.Tensor, dones: torch.Tensor) -> torch.Tensor:
        """Scaled rewards, shape, dtype and device of ``raw`` ``(T, N)``; ``dones`` ``(T, N)``."""
        if self.stat == "return_std":
            return torch.stack([self.returns(raw[t], dones[t]) for t in range(raw.shape[0])])
        if self.stat == "reward_std":
            self.rms.update(raw.reshape(-1).double().cpu())
            scale = torch.sqrt(self.rms.var + self.eps)
        else:
            last = None
            for t in range(raw.shape[0]):
                last = self.filter.update(raw[t].cpu(), dones[t].cpu())
            self.rms.update(last)
            scale = self.rms.var + self.eps
        return raw / scale.to(device=raw.device, dtype=raw.dtype)

    def state_dict(self) -> dict:
        """Tensors and scalars only."""
        return {"returns": self.returns.state_dict(), "filter": self.filter.state_dict(), "rms": self.rms.state_dict()}

    def load_state_dict(self, state: dict) -> None:
        """Restore from :meth:`state_dict` (or from a checkpoint of :class:`DiscountedReturnNormalizer`)."""
        if "returns" not in state:  # written before the scaler had other statistics
            self.returns.load_state_dict(state)
            return
        self.returns.load_state_dict(state["returns"])
        self.filter.load_state_dict(state["filter"])
        self.rms.load_state_dict(state["rms"])
