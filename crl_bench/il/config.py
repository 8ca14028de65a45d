"""The arguments of an imitation-learning run (behaviour cloning or DAgger), one documented field each."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

INSTRUCTION_TASKS = ("instructionnav", "instructionnav_v1")
"""The instruction-following tasks (v0 and v1): evaluated on val_seen and val_unseen, with the
shuffled-instruction control."""
IL_TASKS = (*INSTRUCTION_TASKS, "objectnav", "imagenav")
"""Tasks the imitation learners train on (their goal is fixed per episode: :data:`IL_GOAL_KEYS`)."""
IL_LEARNERS = ("bc", "dagger")
"""The imitation learners."""
VLNCE_EPOCHS = {"bc": 15, "dagger": 4}
"""VLN-CE's ``IL.epochs`` per learner: 15 for teacher forcing (``vlnce_baselines/config/r2r_baselines/
seq2seq.yaml``), 4 per DAgger iteration (``seq2seq_da.yaml``)."""


@dataclass
class ILConfig:
    """Seq2Seq trained on the oracle's actions (VLN-CE's ``IL`` and ``DAGGER`` config sections)."""

    learner: str = "bc"
    """``bc`` (teacher forcing: one iteration of the oracle's own walks) or ``dagger``."""
    task: str = "instructionnav"
    """Task whose ``train`` episodes are imitated: instructionnav (v0), instructionnav_v1, objectnav or imagenav."""
    seed: int = 0
    """Seed of the weights, the minibatch order and DAgger's expert-or-agent coin flips."""
    iterations: int = 10
    """DAgger iterations (VLN-CE: 10; ``bc`` always runs 1)."""
    beta_base: float = 0.75
    """DAgger's p: iteration i executes the oracle's action with probability ``beta_base ** i`` (VLN-CE)."""
    episodes_per_iteration: int | None = None
    """Training episodes collected per iteration (None: the whole fixed ``train`` set; VLN-CE 5000).
    Iteration ``i`` walks a draw of that many distinct ``train`` episodes seeded by ``(seed, i)``
    (:func:`crl_bench.il.trainer.env_collector`), so DAgger's iterations see different episodes."""
    first_iteration_all: bool = False
    """Where the oracle acts alone (beta = 1: BC's one iteration, DAgger's first), take the whole
    ``train`` set instead of ``episodes_per_iteration`` (VLN-CE collects the same number in every
    iteration: False). The ``small`` profile's DAgger sets it: that iteration is encoded from the
    cached oracle walks (:mod:`crl_bench.il.walks`), so it costs no rendering, and DAgger then starts
    from BC's data and adds its live, partly on-policy episodes to it."""
    epochs: int | None = None
    """Passes over the aggregated data per iteration; None: VLN-CE's for the learner
    (:data:`VLNCE_EPOCHS`)."""
    batch_size: int = 5
    """Episodes per minibatch (VLN-CE: 5)."""
    lr: float = 2.5e-4
    """Adam learning rate (VLN-CE: 2.5e-4)."""
    inflection_weight: float = 3.2
    """Loss weight of the steps where the expert's action changes (VLN-CE: 3.2; 1 disables it)."""
    max_episode_steps: int = 500
    """Most steps of a collected episode and of an evaluated one (VLN-CE: 500)."""
    image_size: int = 64
    """Side of the rendered RGB view of collection and evaluation (must match the encoder's input size)."""
    eval_episodes: int | None = None
    """Evaluate on the first N eligible fixed episodes of each evaluation split (None: all)."""
    eval_max_distance: float | None = None
    """Only evaluate fixed episodes whose start geodesic distance is at most this (None: all; ObjectNav
    and ImageNav take their downstream profile's: :func:`crl_bench.profiles.get_il_profile`)."""
    eval_split: str | None = None
    """Evaluate on this one split only (None: every evaluation split of the task,
    :func:`crl_bench.harness.imitation.eval_splits`; InstructionNav's ``val_seen`` and ``val_unseen``)."""
    shuffled_control: bool = True
    """Also evaluate a trained instruction-following policy with shuffled instructions (the
    ``(shuffled)`` control rows, :mod:`crl_bench.harness.imitation`); False skips it (the leaderboard
    shows no control)."""
    seeds: int = 3
    """Seeds (independently trained policies) per (method, task, learner) cell of ``crl-bench run``."""
    normalize_features: bool = True
    """Standardise the frozen visual features per dimension with the statistics of the first
    iteration's training data before the policy's trainable layer
    (:meth:`crl_bench.il.seq2seq.Seq2SeqPolicy.set_feature_stats`; as linear probes do). VLN-CE
    (ImageNet ResNet features, all on one scale) has no such step: False is its setting."""
    hidden_size: int = 512
    """Recurrent policy's state size (VLN-CE Seq2Seq: 512)."""
    rnn_type: str = "gru"
    """Policy RNN: ``gru`` (VLN-CE's state encoder) or ``lstm``."""
    visual_size: int = 256
    """Output of the trainable layer over the frozen visual feature (VLN-CE's RGB fc: 256)."""
    embed_size: int = 50
    """Word embedding size of the instruction encoder (VLN-CE: 50)."""
    instruction_size: int = 128
    """Instruction LSTM hidden size (VLN-CE: 128)."""
    action_embed_size: int = 32
    """Previous-action embedding size (VLN-CE: 32)."""
    goal_embed_size: int = 32
    """ObjectNav category embedding size (habitat-baselines: 32)."""

    def __post_init__(self) -> None:
        if self.learner not in IL_LEARNERS:
            raise ValueError(f"learner must be 'bc' or 'dagger', got {self.learner!r}")
        if self.rnn_type not in ("gru", "lstm"):
            raise ValueError(f"rnn_type must be 'gru' or 'lstm', got {self.rnn_type!r}")
        if not 0.0 <= self.beta_base <= 1.0:
            raise ValueError(f"beta_base must be in [0, 1], got {self.beta_base}")
        if self.task not in IL_TASKS:
            raise ValueError(f"task must be one of {', '.join(IL_TASKS)} for imitation learning, got {self.task!r}")
        if self.episodes_per_iteration is not None and self.episodes_per_iteration < 1:
            raise ValueError(f"episodes_per_iteration must be >= 1 or None, got {self.episodes_per_iteration}")
        if self.eval_episodes is not None and self.eval_episodes < 1:
            raise ValueError(f"eval_episodes must be >= 1 or None, got {self.eval_episodes}")
        if self.epochs is not None and self.epochs < 1:
            raise ValueError(f"epochs must be >= 1 or None, got {self.epochs}")
        for name in ("iterations", "batch_size", "max_episode_steps", "image_size", "seeds"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)}")

    def differences(self, recorded: dict) -> list[str]:
        """The fields whose value in ``recorded`` (a config saved as a dict) differs from this one's; a
        field missing there (saved before it existed) counts as its default."""
        from crl_bench.config_flags import differences  # (tyro, which it imports, only when asked)

        return differences(self, recorded)

    def replace(self, **changes) -> ILConfig:
        """A copy with ``changes`` (validated again)."""
        return dataclasses.replace(self, **changes)

    @property
    def num_epochs(self) -> int:
        """Epochs actually run per iteration: ``epochs``, or VLN-CE's for the learner."""
        return self.epochs if self.epochs is not None else VLNCE_EPOCHS[self.learner]

    @property
    def num_iterations(self) -> int:
        """Iterations actually run: 1 for ``bc``, ``iterations`` for ``dagger``."""
        return 1 if self.learner == "bc" else self.iterations
