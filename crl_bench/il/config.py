"""The arguments of an imitation-learning run (behaviour cloning or DAgger), one documented field each."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass
class ILConfig:
    """Seq2Seq trained on the oracle's actions (VLN-CE's ``IL`` and ``DAGGER`` config sections)."""

    learner: str = "bc"
    """``bc`` (teacher forcing: one iteration of the oracle's own walks) or ``dagger``."""
    task: str = "instructionnav"
    """Task whose ``train`` episodes are imitated: instructionnav, objectnav or imagenav."""
    seed: int = 0
    """Seed of the weights, the minibatch order and DAgger's expert-or-agent coin flips."""
    iterations: int = 10
    """DAgger iterations (VLN-CE: 10; ``bc`` always runs 1)."""
    beta_base: float = 0.75
    """DAgger's p: iteration i executes the oracle's action with probability ``beta_base ** i`` (VLN-CE)."""
    episodes_per_iteration: int | None = None
    """Training episodes collected per iteration (None: the whole fixed ``train`` set; VLN-CE 5000)."""
    epochs: int = 4
    """Passes over the aggregated data per iteration (VLN-CE: 4)."""
    batch_size: int = 5
    """Episodes per minibatch (VLN-CE: 5)."""
    lr: float = 2.5e-4
    """Adam learning rate (VLN-CE: 2.5e-4)."""
    inflection_weight: float = 3.2
    """Loss weight of the steps where the expert's action changes (VLN-CE: 3.2; 1 disables it)."""
    max_episode_steps: int = 500
    """Most steps of a collected episode (VLN-CE: 500)."""
    image_size: int = 64
    """Side of the rendered RGB view (must match the encoder's input size)."""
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
    device: str = "cpu"
    """Torch device of training and collection."""

    def __post_init__(self) -> None:
        if self.learner not in ("bc", "dagger"):
            raise ValueError(f"learner must be 'bc' or 'dagger', got {self.learner!r}")
        if self.rnn_type not in ("gru", "lstm"):
            raise ValueError(f"rnn_type must be 'gru' or 'lstm', got {self.rnn_type!r}")
        if not 0.0 <= self.beta_base <= 1.0:
            raise ValueError(f"beta_base must be in [0, 1], got {self.beta_base}")
        for name in ("iterations", "epochs", "batch_size", "max_episode_steps"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)}")

    @property
    def num_iterations(self) -> int:
        """Iterations actually run: 1 for ``bc``, ``iterations`` for ``dagger``."""
        return 1 if self.learner == "bc" else self.iterations
