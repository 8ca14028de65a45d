"""The habitat-style recurrent actor-critic used by every PPO agent (the paper, l. 599: docs/fidelity.md).

Architecture (as habitat-baselines' ``PointNavResNetNet``, with our goal sensors)::

    rgb (N, H, W, 3) uint8 --/255, channels first--> encoder --> Linear + ReLU (visual fc, 512)
    imagegoal (N, H, W, 3) --> the SAME encoder (shared weights) --> its own Linear + ReLU (512)
    pointgoal (rho, phi)   --> (rho, cos phi, sin phi) --> Linear (32)
    gps_compass (x, y, th) --> (x, y, cos th, sin th) --> Linear (32)
    objectgoal (N, 1)      --> Embedding(num_categories, 32)
    previous action        --> Embedding(num_actions + 1, 32); index ``num_actions`` = "none"
    concat --> 1-layer LSTM(hidden_size) --> actor Linear(num_actions) (Categorical)
                                         --> critic Linear(1)

Recurrent state: a tuple ``(h, c)`` of two tensors shaped ``(1, B, hidden_size)`` (the layout of
``nn.LSTM``; the env dimension is dim 1). :class:`crl_bench.rl.storage.RolloutStorage` stores it as
such a tuple.

Episode starts: wherever ``episode_starts[i]`` is true, the state of env ``i`` is multiplied by
zero and its previous action replaced by the "none" index *before* the step, so callers simply pass
the raw state and last action and the flag ``done`` of the previous step.

Frozen encoder (``freeze_encoder=True``, the downstream protocol): the encoder's parameters have
``requires_grad=False``, it stays in eval mode whatever :meth:`ActorCritic.train` is called with,
and its features are computed under ``torch.no_grad()``.

Feature cache (fast path): :meth:`ActorCritic.features` returns the encoder outputs of an
observation batch as ``{"_features": (B, F)}`` (plus ``"_imagegoal_features"`` for ImageNav). Any
observation dict that carries these keys skips the encoder (``rgb`` / ``imagegoal`` may then be
absent). With a frozen encoder this lets a trainer store ``F``-dim features in its rollout buffer
instead of images; with a trainable encoder such cached features are treated as constants.
"""

from __future__ import annotations

import torch
import torch.nn as nn
from torch.distributions import Categorical

__all__ = ["ActorCritic", "run_rnn_over_episodes", "GOAL_KEYS", "FEATURES_KEY", "IMAGEGOAL_FEATURES_KEY", "State"]

#: The goal sensors the policy understands (``None`` = no goal, e.g. exploration; ``gps_compass``:
#: the explorer's own position and heading relative to its start, no goal).
GOAL_KEYS = ("pointgoal_with_gps_compass", "objectgoal", "imagegoal", "gps_compass")
#: Observation key of precomputed encoder features of ``rgb`` (``(B, encoder.feature_dim)``).
FEATURES_KEY = "_features"
#: Observation key of precomputed encoder features of ``imagegoal``.
IMAGEGOAL_FEATURES_KEY = "_imagegoal_features"

#: The LSTM state ``(h, c)``, each ``(1, B, hidden_size)``.
State = tuple[torch.Tensor, torch.Tensor]


def _require(obs: dict, key: str, why: str) -> torch.Tensor:
    if key not in obs:
        raise ValueError(f"observation is missing required key {key!r} ({why}); got keys {sorted(obs)}")
    return obs[key]


def to_image(x: torch.Tensor) -> torch.Tensor:
    """``(B, H, W, 3)`` values in [0, 255] (uint8 normally) -> float ``(B, 3, H, W)`` in [0, 1]."""
    if x.ndim != 4 or x.shape[-1] != 3:
        raise ValueError(f"expected channels-last images (B, H, W, 3); got {tuple(x.shape)}")
    return x.permute(0, 3, 1, 2).float() / 255.0


class ActorCritic(nn.Module):
    """Recurrent (LSTM) actor-critic over RGB plus an optional goal sensor.

    Args:
        encoder: a visual encoder (``crl_bench.models.encoders``): float ``(B, 3, H, W)`` in
            [0, 1] -> ``(B, encoder.feature_dim)``.
        goal: one of :data:`GOAL_KEYS` or ``None``.
        num_actions: size of the discrete action space (6 for our navigation tasks).
        hidden_size: LSTM hidden size (512 as habitat).
        num_categories: number of ObjectNav goal categories (17).
        freeze_encoder: freeze the encoder (see the module docstring).
        visual_size: output of the visual fc (and of the image-goal fc); default ``hidden_size``
            (habitat: 512).
        embed_size: size of the goal and previous-action embeddings (32 as habitat).
        visual_input: what the trainable visual layer reads: ``"pooled"`` (the encoder's pooled
            feature, the paper's text) or ``"spatial"`` (its last spatial map, flattened: the CRL
            authors' downstream code, a linear layer over the frozen backbone's map).
        stop_logit_init: initial bias of action 0's (STOP's) logit; 0 is habitat's zero bias. A
            negative value lowers the untrained policy's chance of stopping at once (with 6
            actions, -3 gives P(STOP) ~ 0.01 instead of 1/6), so early episodes last long enough
            to be learnt from.

    Attributes:
        encoder, visual_fc, goal_fc (ImageNav), goal_embed (PointNav: Linear(3, 32); ObjectNav:
        Embedding), prev_action_embed, rnn (``nn.LSTM``), actor, critic; ``none_action`` is the
        previous-action index meaning "no previous action" (= ``num_actions``).
    """

    def __init__(
        self,
        encoder: nn.Module,
        goal: str | None,
        num_actions: int = 6,
        hidden_size: int = 512,
        num_categories: int = 17,
        freeze_encoder: bool = False,
        *,
        visual_size: int | None = None,
        embed_size: int = 32,
        stop_logit_init: float = 0.0,
        visual_input: str = "pooled",
    ):
        super().__init__()
        if goal is not None and goal not in GOAL_KEYS:
            raise ValueError(f"unknown goal {goal!r}; valid goals: {', '.join(GOAL_KEYS)} or None")
        feature_dim = int(getattr(encoder, "feature_dim", 0))
        if feature_dim <= 0:
            raise ValueError("encoder must expose a positive .feature_dim")
        self.goal = goal
        self.num_actions = int(num_actions)
        self.hidden_size = int(hidden_size)
        self.num_categories = int(num_categories)
        self.freeze_encoder = bool(freeze_encoder)
        self.none_action = self.num_actions
        visual_size = self.hidden_size if visual_size is None else int(visual_size)

        if visual_input not in ("pooled", "spatial"):
            raise ValueError(f"visual_input must be 'pooled' or 'spatial', got {visual_input!r}")
        self.visual_input = visual_input
        if visual_input == "spatial":
            feature_dim = encoder.spatial_dim()
        self.encoder = encoder
        self.visual_fc = nn.Sequential(nn.Linear(feature_dim, visual_size), nn.ReLU(inplace=True))
        in_dim = visual_size + embed_size
        self.goal_fc: nn.Module | None = None
        self.goal_embed: nn.Module | None = None
        if goal == "imagegoal":
            self.goal_fc = nn.Sequential(nn.Linear(feature_dim, visual_size), nn.ReLU(inplace=True))
            in_dim += visual_size
        elif goal == "pointgoal_with_gps_compass":
            self.goal_embed = nn.Linear(3, embed_size)
            in_dim += embed_size
        elif goal == "gps_compass":
            self.goal_embed = nn.Linear(4, embed_size)
            in_dim += embed_size
        elif goal == "objectgoal":
            self.goal_embed = nn.Embedding(self.num_categories, embed_size)
            in_dim += embed_size
        self.prev_action_embed = nn.Embedding(self.num_actions + 1, embed_size)
        self.rnn = nn.LSTM(in_dim, self.hidden_size, num_layers=1)
        self.actor = nn.Linear(self.hidden_size, self.num_actions)
        self.critic = nn.Linear(self.hidden_size, 1)
        self._init_weights()
        with torch.no_grad():
            self.actor.bias[0] = float(stop_logit_init)

        if self.freeze_encoder:
            for p in self.encoder.parameters():
                p.requires_grad_(False)
            self.encoder.eval()

    def _init_weights(self) -> None:
        """habitat-baselines' initialisation: orthogonal LSTM/heads, zero biases, small actor gain."""
        for name, p in self.rnn.named_parameters():
            if "weight" in name:
                nn.init.orthogonal_(p)
            else:
                nn.init.zeros_(p)
        nn.init.orthogonal_(self.actor.weight, gain=0.01)
        nn.init.zeros_(self.actor.bias)
        nn.init.orthogonal_(self.critic.weight)
        nn.init.zeros_(self.critic.bias)

    def train(self, mode: bool = True) -> ActorCritic:
        """As ``nn.Module.train``, but a frozen encoder always stays in eval mode."""
        super().train(mode)
        if self.freeze_encoder:
            self.encoder.eval()
        return self

    # ------------------------------------------------------------------ state

    def initial_state(self, batch_size: int, device: torch.device | str | None = None) -> State:
        """Zero LSTM state ``(h, c)``, each ``(1, batch_size, hidden_size)``, on the policy's device."""
        if device is None:
            device = self.actor.weight.device
        shape = (1, int(batch_size), self.hidden_size)
        return (torch.zeros(shape, device=device), torch.zeros(shape, device=device))

    # --------------------------------------------------------------- features

    def _encode(self, images: torch.Tensor) -> torch.Tensor:
        x = to_image(images)
        fn = self.encoder if self.visual_input == "pooled" else (lambda v: self.encoder.spatial_map(v).flatten(1))
        if self.freeze_encoder:
            with torch.no_grad():
                return fn(x)
        return fn(x)

    def features(self, obs: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        """Encoder outputs of a flat batch: ``{"_features": (B, F)}`` (+ ``"_imagegoal_features"``).

        Keys already present in ``obs`` are passed through unchanged. Merge the result into an
        observation dict to skip the encoder on later calls (the feature-cache fast path).
        """
        out = {}
        if FEATURES_KEY in obs:
            out[FEATURES_KEY] = obs[FEATURES_KEY]
        else:
            out[FEATURES_KEY] = self._encode(_require(obs, "rgb", "the agent's RGB view"))
        if self.goal == "imagegoal":
            if IMAGEGOAL_FEATURES_KEY in obs:
                out[IMAGEGOAL_FEATURES_KEY] = obs[IMAGEGOAL_FEATURES_KEY]
            else:
                out[IMAGEGOAL_FEATURES_KEY] = self._encode(_require(obs, "imagegoal", "goal of this policy"))
        return out

    def _embed_obs(self, obs: dict[str, torch.Tensor]) -> torch.Tensor:
        """Flat ``(B, ...)`` observations -> ``(B, visual_size [+ goal])`` non-recurrent input part."""
        if self.goal is not None and self.goal != "imagegoal":
            _require(obs, self.goal, "goal of this policy")
        feats = self.features(obs)
        parts = [self.visual_fc(feats[FEATURES_KEY])]
        if self.goal == "imagegoal":
            parts.append(self.goal_fc(feats[IMAGEGOAL_FEATURES_KEY]))
        elif self.goal == "pointgoal_with_gps_compass":
            g = obs[self.goal].float().reshape(-1, 2)
            rho, phi = g[:, 0], g[:, 1]
            parts.append(self.goal_embed(torch.stack([rho, torch.cos(phi), torch.sin(phi)], dim=-1)))
        elif self.goal == "gps_compass":
            g = obs[self.goal].float().reshape(-1, 3)
            parts.append(self.goal_embed(torch.stack([g[:, 0], g[:, 1], torch.cos(g[:, 2]), torch.sin(g[:, 2])], -1)))
        elif self.goal == "objectgoal":
            cat = obs[self.goal].long().reshape(-1)
            if cat.numel() and (int(cat.min()) < 0 or int(cat.max()) >= self.num_categories):
                raise ValueError(
                    f"objectgoal indices must be in [0, {self.num_categories}); got min {int(cat.min())}, "
                    f"max {int(cat.max())}"
                )
            parts.append(self.goal_embed(cat))
        return torch.cat(parts, dim=-1)

    def _prev_action_embedding(self, prev_actions: torch.Tensor, episode_starts: torch.Tensor) -> torch.Tensor:
        prev = prev_actions.to(episode_starts.device).long()
        prev = torch.where(episode_starts.bool(), torch.full_like(prev, self.none_action), prev)
        return self.prev_action_embed(prev)

    # ---------------------------------------------------------------- forward

    def forward(
        self,
        obs: dict[str, torch.Tensor],
        state: State,
        prev_actions: torch.Tensor,
        episode_starts: torch.Tensor,
    ) -> tuple[Categorical, torch.Tensor, State]:
        """One step for N envs, with gradients: ``(Categorical over (N, A), values (N,), new_state)``.

        Args:
            obs: dict of ``(N, ...)`` tensors (``rgb`` or ``_features``, plus the goal key).
            state: ``(h, c)``, each ``(1, N, hidden_size)``.
            prev_actions: ``(N,)`` int, the action taken at the previous step (ignored where
                ``episode_starts``).
            episode_starts: ``(N,)`` bool, this observation is the first of a new episode.
        """
        starts = episode_starts.to(device=self.actor.weight.device).bool().reshape(-1)
        x = torch.cat([self._embed_obs(obs), self._prev_action_embedding(prev_actions.reshape(-1), starts)], dim=-1)
        keep = (~starts).float().view(1, -1, 1)
        h, c = state
        out, (h, c) = self.rnn(x.unsqueeze(0), (h * keep, c * keep))
        out = out.squeeze(0)
        return Categorical(logits=self.actor(out)), self.critic(out).squeeze(-1), (h, c)

    @torch.no_grad()
    def act(
        self,
        obs: dict[str, torch.Tensor],
        state: State,
        prev_actions: torch.Tensor,
        episode_starts: torch.Tensor,
        deterministic: bool = False,
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, State]:
        """Sample (or, with ``deterministic``, take the argmax) action for one step, without grads.

        Shapes as :meth:`forward`. Returns ``(actions (N,) int64, log_probs (N,), values (N,),
        new_state)``.
        """
        dist, values, new_state = self(obs, state, prev_actions, episode_starts)
        actions = dist.probs.argmax(dim=-1) if deterministic else dist.sample()
        return actions, dist.log_prob(actions), values, new_state

    @torch.no_grad()
    def get_value(
        self,
        obs: dict[str, torch.Tensor],
        state: State,
        prev_actions: torch.Tensor,
        episode_starts: torch.Tensor,
    ) -> torch.Tensor:
        """Critic value ``(N,)`` of one step (no grads); e.g. the bootstrap value after a rollout."""
        return self(obs, state, prev_actions, episode_starts)[1]

    def evaluate_actions(
        self,
        obs_seq: dict[str, torch.Tensor],
        state0: State,
        prev_actions_seq: torch.Tensor,
        episode_starts_seq: torch.Tensor,
        actions_seq: torch.Tensor,
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Log-probs, entropies and values of ``actions_seq`` over whole ``(T, B)`` sequences.

        The encoder and embeddings run once over all ``T * B`` frames; the LSTM then runs from
        ``state0`` (each ``(1, B, hidden)``) over time, zeroing the state of env ``b`` before step
        ``t`` wherever ``episode_starts_seq[t, b]``, exactly as stepping :meth:`forward` would
        (every episode fragment is one sequence of a single packed LSTM call:
        :func:`run_rnn_over_episodes`).

        Args:
            obs_seq: dict of ``(T, B, ...)`` tensors.
            state0: the LSTM state before step 0.
            prev_actions_seq, episode_starts_seq, actions_seq: ``(T, B)``.

        Returns:
            ``(log_probs, entropy, values)``, each ``(T, B)``, with gradients.
        """
        num_steps, batch = actions_seq.shape[:2]
        flat = {k: v.reshape(num_steps * batch, *v.shape[2:]) for k, v in obs_seq.items()}
        starts = episode_starts_seq.to(device=self.actor.weight.device).bool().reshape(num_steps, batch)
        x = torch.cat(
            [
                self._embed_obs(flat),
                self._prev_action_embedding(prev_actions_seq.reshape(-1), starts.reshape(-1)),
            ],
            dim=-1,
        ).view(num_steps, batch, -1)

        out = run_rnn_over_episodes(self.rnn, x, state0, starts).reshape(num_steps * batch, -1)

        dist = Categorical(logits=self.actor(out))
        actions = actions_seq.reshape(-1).to(out.device).long()
        log_probs = dist.log_prob(actions).view(num_steps, batch)
        entropy = dist.entropy().view(num_steps, batch)
        values = self.critic(out).view(num_steps, batch)
        return log_probs, entropy, values


def run_rnn_over_episodes(rnn: nn.LSTM, x: torch.Tensor, state0: State, starts: torch.Tensor) -> torch.Tensor:
    """Outputs ``(T, B, hidden)`` of ``rnn`` over ``x`` ``(T, B, D)`` from ``state0``, with the state of
    env ``b`` zeroed before step ``t`` wherever ``starts[t, b]`` (``(T, B)`` bool).

    Each env's steps are cut into episode fragments at its starts; all fragments run as the
    sequences of one ``PackedSequence`` call (habitat-lab's packing in ``rnn_state_encoder``):
    each env's first fragment from its ``state0`` (zeroed if ``starts[0, b]``), later ones from
    zeros. Cost grows with the longest fragment, not with the number of starts, so a policy
    that ends an episode every step (STOP at once) trains as fast as one that walks.
    """
    num_steps, batch = starts.shape
    h0, c0 = state0
    if num_steps == 1 or not bool(starts[1:].any()):  # one fragment per env: a plain call
        keep = (~starts[0]).to(x.dtype).view(1, -1, 1)
        return rnn(x, (h0 * keep, c0 * keep))[0]
    first = starts.clone()
    first[0] = True
    env_of, t_of = first.t().nonzero(as_tuple=True)  # fragments, ordered by env then time
    nxt = torch.roll(t_of, -1)
    same_env = torch.roll(env_of, -1) == env_of
    same_env[-1] = False
    lengths = torch.where(same_env, nxt, torch.full_like(nxt, num_steps)) - t_of
    span = torch.arange(int(lengths.max()), device=x.device).view(-1, 1)  # (L, 1)
    valid = span < lengths.view(1, -1)  # (L, F)
    times = (t_of.view(1, -1) + span).clamp(max=num_steps - 1)  # (L, F)
    envs = env_of.view(1, -1).expand_as(times)
    padded = x[times, envs]  # (L, F, D)
    from_state0 = (t_of == 0) & ~starts[0, env_of]
    keep = from_state0.to(x.dtype).view(1, -1, 1)
    h = h0[:, env_of] * keep
    c = c0[:, env_of] * keep
    packed = nn.utils.rnn.pack_padded_sequence(padded, lengths.cpu(), enforce_sorted=False)
    out, _ = rnn(packed, (h, c))
    out, _ = nn.utils.rnn.pad_packed_sequence(out, total_length=padded.shape[0])  # (L, F, H)
    result = out.new_zeros(num_steps, batch, out.shape[-1])
    result[times[valid], envs[valid]] = out[valid]
    return result
