"""The PPO settings every trainer of the project is typed on (:class:`PPOConfig`); pretraining and
the downstream agents extend them (:mod:`crl_bench.profiles`)."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass


@dataclass(frozen=True)
class PPOConfig:
    """PPO with an LSTM policy (habitat's defaults): the fields pretraining and downstream share."""

    seed: int = 0
    """Seed of envs, networks and augmentations."""
    backend: str = "auto"
    """Env backend: cpu (processes), gpu (ManiSkill physx_cuda), auto."""
    image_size: int = 128
    """RGB observation size (the authors' code; the paper's text says 256)."""
    hidden_size: int = 512
    """LSTM hidden size of the policy."""
    num_minibatches: int = 2
    """Minibatches per epoch (split over envs: whole sequences for the LSTM)."""
    lr: float = 2.5e-4
    """Policy Adam learning rate (the paper's "0.0025" read as habitat's 2.5e-4)."""
    adam_eps: float = 1e-5
    """Adam epsilon of the policy optimiser."""
    gamma: float = 0.99
    """Discount."""
    gae_lambda: float = 0.95
    """GAE lambda (habitat's tau)."""
    clip_coef: float = 0.2
    """PPO clip range."""
    entropy_coef: float = 0.01
    """Entropy bonus coefficient."""
    value_coef: float = 0.5
    """Value loss coefficient."""
    max_grad_norm: float = 0.5
    """Gradient norm clip."""
    normalize_advantages: bool = True
    """Standardise the advantages of each minibatch (cleanrl; habitat-baselines' configs set
    ``use_normalized_advantage: False``)."""
    rollout_steps: int = 128
    """Steps per env per PPO rollout."""
    ppo_epochs: int = 4
    """PPO epochs per rollout."""
    total_frames: int = 10_000_000
    """Environment frames collected over the run (over every env and worker)."""
    checkpoint_every: int = 10
    """Updates between atomic checkpoints."""
    device: str = "auto"
    """Torch device for learning: cpu, cuda, auto."""
    wandb: bool = False
    """Also log to wandb (offline mode unless WANDB_MODE is set; ``pip install 'crl-bench[wandb]'``)."""
    worker_restarts: int = 3
    """Times the env worker processes (CPU backend, num_envs > 1) are replaced after one dies or hangs,
    episodes in flight ending truncated; the next failure stops the run with EnvWorkerError, its last
    checkpoint kept (crl_bench/envs/workers.py)."""
    worker_timeout_s: float = 600.0
    """Seconds an env worker may take to build its env or answer a reset, step or call (house loads
    included) before it counts as hung and is replaced."""

    def replace(self, **changes):
        """A copy with some fields changed (unknown field names raise)."""
        return dataclasses.replace(self, **changes)

    def vector_kwargs(self) -> dict:
        """The settings of :func:`crl_bench.envs.vector.make_vector_env` this config holds (the
        backend and the worker restarts and timeout)."""
        return {"backend": self.backend, "worker_restarts": self.worker_restarts,
                "worker_timeout_s": self.worker_timeout_s}

    def __post_init__(self):
        restarts = self.worker_restarts
        if isinstance(restarts, bool) or not isinstance(restarts, int) or restarts < 0:
            raise ValueError(f"worker_restarts must be an int >= 0, got {self.worker_restarts!r}")
        if isinstance(self.worker_timeout_s, bool) or not isinstance(self.worker_timeout_s, (int, float)) \
                or not self.worker_timeout_s > 0:
            raise ValueError(f"worker_timeout_s must be a number of seconds > 0, got {self.worker_timeout_s!r}")
        if self.wandb:
            from crl_bench.tracking import check_wandb

            check_wandb()  # when the config is built, not after the first rollout
