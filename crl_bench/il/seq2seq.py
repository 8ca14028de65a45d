"""VLN-CE's Seq2Seq agent over frozen visual features (Krantz et al. 2020, ``Seq2SeqPolicy``).

Architecture (VLN-CE's ``Seq2SeqNet`` with our single RGB encoder)::

    frozen visual feature (F,)      --> Linear + ReLU (visual_size)
    goal, per episode (one of):
      instruction ids (L,), length  --> Embedding(vocab, 50, pad 0) --> LSTM(128), final state
      objectgoal (1,)               --> Embedding(num_categories, 32)
      imagegoal feature (F,)        --> Linear + ReLU (visual_size)
    previous action                 --> Embedding(num_actions + 1, 32); index num_actions = "none"
    concat --> GRU (or LSTM) (hidden_size) --> Linear(num_actions): the action logits

The visual features come from any encoder in the common format
(:func:`crl_bench.checkpoint.load_encoder`), computed once per frame by the data collector
(:mod:`crl_bench.il.data`) and standardised with the training data's statistics
(:meth:`Seq2SeqPolicy.set_feature_stats`), so the network here never sees pixels -- except for ``scratch``
(the paper's "From Scratch": the agent trained end to end): given a ``pixel_encoder``, the policy's "features" are the
uint8 frames ``(..., 3, H, W)`` themselves (:class:`RawFrames` is the collector's encoder then),
encoded by that trainable encoder inside the policy, so the imitation loss trains it too. Goals
that do not change within an episode are embedded once per episode; PointNav's per-step goal is
not supported.
"""

from __future__ import annotations

import torch
import torch.nn as nn
from torch.nn.utils.rnn import pack_padded_sequence, pad_packed_sequence

__all__ = ["Seq2SeqPolicy", "RawFrames", "IL_GOAL_KEYS", "INSTRUCTION_KEY", "LENGTH_KEY", "IMAGEGOAL_KEY"]

INSTRUCTION_KEY = "instruction"
"""Observation of the instruction's token ids (0-padded)."""
LENGTH_KEY = "instruction_length"
"""Observation of the instruction's number of tokens."""
IMAGEGOAL_KEY = "imagegoal"
"""Observation of ImageNav's goal image (the policy reads its frozen feature)."""
IL_GOAL_KEYS = (INSTRUCTION_KEY, "objectgoal", IMAGEGOAL_KEY)
"""The goals the Seq2Seq agent reads (``None`` too: a blind-to-goal agent)."""


class RawFrames(nn.Module):
    """The data collector's "encoder" of a policy with a ``pixel_encoder`` (``scratch``): float
    ``(B, 3, H, W)`` images in [0, 1] (:func:`crl_bench.models.policy.to_image`) back to the uint8
    frames ``(B, 3, H, W)`` they were made from, so episodes keep frames (1 byte per value)."""

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return (x * 255.0).round().clamp(0, 255).to(torch.uint8)


class Seq2SeqPolicy(nn.Module):
    """Recurrent policy over ``[visual, goal, previous action]`` (see the module docstring).

    Args:
        feature_dim: size of the frozen visual features.
        goal: one of :data:`IL_GOAL_KEYS` or ``None``.
        num_actions: size of the discrete action space (6).
        vocab_size: instruction vocabulary size (``goal="instruction"``).
        num_categories: ObjectNav categories (``goal="objectgoal"``).
        hidden_size, rnn_type, visual_size, embed_size, instruction_size, action_embed_size,
        goal_embed_size: as :class:`crl_bench.il.config.ILConfig`'s fields.
        pixel_encoder: a trainable visual encoder (``(B, 3, H, W)`` float in [0, 1] -> ``(B, feature_dim)``)
            applied inside the policy to uint8 frames given as the features (``scratch``); None: the
            features are a frozen encoder's, computed outside.

    The recurrent state is ``(layers, B, hidden)`` for a GRU, a tuple of two for an LSTM.
    """

    def __init__(self, feature_dim: int, goal: str | None, num_actions: int = 6, *, vocab_size: int = 0,
                 num_categories: int = 17, hidden_size: int = 512, rnn_type: str = "gru", visual_size: int = 256,
                 embed_size: int = 50, instruction_size: int = 128, action_embed_size: int = 32,
                 goal_embed_size: int = 32, pixel_encoder: nn.Module | None = None):
        super().__init__()
        if goal is not None and goal not in IL_GOAL_KEYS:
            raise ValueError(f"unknown goal {goal!r}; valid goals: {', '.join(IL_GOAL_KEYS)} or None")
        if goal == INSTRUCTION_KEY and vocab_size < 2:
            raise ValueError("an instruction policy needs vocab_size >= 2 (pad and unknown)")
        self.goal, self.num_actions, self.none_action = goal, int(num_actions), int(num_actions)
        self.hidden_size, self.rnn_type = int(hidden_size), rnn_type
        self.pixel_encoder = pixel_encoder
        self.register_buffer("feature_mean", torch.zeros(feature_dim))
        self.register_buffer("feature_std", torch.ones(feature_dim))
        self.visual_fc = nn.Sequential(nn.Linear(feature_dim, visual_size), nn.ReLU())
        in_dim = visual_size + action_embed_size
        if goal == INSTRUCTION_KEY:
            self.word_embed = nn.Embedding(vocab_size, embed_size, padding_idx=0)
            self.instruction_rnn = nn.LSTM(embed_size, instruction_size, batch_first=True)
            in_dim += instruction_size
        elif goal == "objectgoal":
            self.goal_embed = nn.Embedding(num_categories, goal_embed_size)
            in_dim += goal_embed_size
        elif goal == IMAGEGOAL_KEY:
            self.goal_fc = nn.Sequential(nn.Linear(feature_dim, visual_size), nn.ReLU())
            in_dim += visual_size
        self.prev_action_embed = nn.Embedding(self.num_actions + 1, action_embed_size)
        rnn_cls = {"gru": nn.GRU, "lstm": nn.LSTM}.get(rnn_type)
        if rnn_cls is None:
            raise ValueError(f"rnn_type must be 'gru' or 'lstm', got {rnn_type!r}")
        self.rnn = rnn_cls(in_dim, self.hidden_size)
        self.action_head = nn.Linear(self.hidden_size, self.num_actions)

    # ------------------------------------------------------------------ goal
    def embed_goal(self, goal: dict[str, torch.Tensor]) -> torch.Tensor | None:
        """Per-episode goal embedding ``(B, D)`` (None without a goal).

        ``goal`` holds ``(B, ...)`` tensors: ``instruction`` ids + ``instruction_length``,
        ``objectgoal``, or ``imagegoal`` (the goal image's frozen feature ``(B, F)``).
        """
        if self.goal is None:
            return None
        if self.goal == INSTRUCTION_KEY:
            ids = goal[INSTRUCTION_KEY].long()
            lengths = goal[LENGTH_KEY].long().reshape(-1).clamp(min=1).cpu()
            packed = pack_padded_sequence(self.word_embed(ids), lengths, batch_first=True, enforce_sorted=False)
            return self.instruction_rnn(packed)[1][0][-1]  # the final hidden state (VLN-CE)
        if self.goal == "objectgoal":
            return self.goal_embed(goal["objectgoal"].long().reshape(-1))
        return self.goal_fc(self.visual(goal[IMAGEGOAL_KEY]))

    def set_feature_stats(self, features: torch.Tensor, min_std: float = 1e-5) -> None:
        """Standardise the frozen features from now on with the per-dimension mean and standard
        deviation of ``features`` ``(N, F)`` (the training data's; ``min_std`` guards dead units).
        A fixed affine map before the trainable layer leaves what the policy can represent as it
        is, but puts every encoder's features on one scale, as linear probes do (MAE's linear
        probe: a BatchNorm without affine parameters): encoders are then compared by what their
        features tell, not by their magnitude (the small study's CRL features vary ~13x more
        across frames than a random-init encoder's). Kept in the state dict (buffers)."""
        features = features.reshape(-1, features.shape[-1]).double()
        self.feature_mean.copy_(features.mean(0).float())
        self.feature_std.copy_(features.std(0, correction=0).clamp_min(min_std).float())

    def visual(self, features: torch.Tensor, mask: torch.Tensor | None = None) -> torch.Tensor:
        """The visual features the policy reads: ``features`` standardised (:meth:`set_feature_stats`;
        the identity until it is called), or with a
        ``pixel_encoder``, the uint8 frames ``(*lead, 3, H, W)`` encoded to ``(*lead, F)`` -- only
        where ``mask`` (``lead``-shaped bool) is true, zeros elsewhere (padding costs no encoding)."""
        if self.pixel_encoder is None:
            return (features.float() - self.feature_mean) / self.feature_std
        lead = features.shape[:-3]
        flat = features.reshape(-1, *features.shape[-3:])
        if mask is None:
            return self.pixel_encoder(flat.float() / 255.0).reshape(*lead, -1)
        keep = mask.reshape(-1)
        encoded = self.pixel_encoder(flat[keep].float() / 255.0)
        out = encoded.new_zeros(flat.shape[0], encoded.shape[-1])
        out[keep] = encoded
        return out.reshape(*lead, -1)

    def _inputs(self, features: torch.Tensor, goal_embedding: torch.Tensor | None,
                prev_actions: torch.Tensor, mask: torch.Tensor | None = None) -> torch.Tensor:
        parts = [self.visual_fc(self.visual(features, mask)), self.prev_action_embed(prev_actions.long())]
        if goal_embedding is not None:
            parts.append(goal_embedding.expand(*prev_actions.shape, goal_embedding.shape[-1]))
        return torch.cat(parts, dim=-1)

    # ------------------------------------------------------------------ forward
    def initial_state(self, batch_size: int):
        """Zero recurrent state for ``batch_size`` episodes."""
        z = self.action_head.weight.new_zeros(1, int(batch_size), self.hidden_size)
        return (z, z.clone()) if self.rnn_type == "lstm" else z

    def step(self, features: torch.Tensor, goal_embedding: torch.Tensor | None, prev_actions: torch.Tensor,
             state) -> tuple[torch.Tensor, object]:
        """One step of ``B`` episodes: features ``(B, F)``, previous actions ``(B,)`` (``none_action``
        at an episode's first step) -> ``(logits (B, A), new state)``."""
        x = self._inputs(features, goal_embedding, prev_actions).unsqueeze(0)
        out, state = self.rnn(x, state)
        return self.action_head(out[0]), state

    def forward(self, features: torch.Tensor, goal: dict[str, torch.Tensor], prev_actions: torch.Tensor,
                lengths: torch.Tensor) -> torch.Tensor:
        """Logits ``(T, B, A)`` of whole episodes (teacher forcing), each from a zero state.

        Args:
            features: ``(T, B, F)`` frozen visual features (or, with a ``pixel_encoder``, ``(T, B, 3, H, W)``
                uint8 frames), padded past each episode's length.
            goal: per-episode goal tensors (:meth:`embed_goal`).
            prev_actions: ``(T, B)`` the actions executed before each step (``none_action`` first).
            lengths: ``(B,)`` steps of each episode; logits past them are padding (the loss masks them).
        """
        g = self.embed_goal(goal)
        mask = torch.arange(prev_actions.shape[0])[:, None] < lengths.cpu()[None, :]
        x = self._inputs(features, None if g is None else g.unsqueeze(0), prev_actions, mask)
        packed = pack_padded_sequence(x, lengths.cpu().long(), enforce_sorted=False)
        out, _ = pad_packed_sequence(self.rnn(packed)[0], total_length=x.shape[0])
        return self.action_head(out)
