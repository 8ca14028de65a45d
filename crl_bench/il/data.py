"""Imitation data: episodes of frozen features labelled with the oracle's actions.

:func:`collect_episode` walks one fixed episode of a task env, computing the frozen encoder's
feature of every frame once (the frames themselves are not kept, so the data of a CPU run fits in
memory and training never runs the encoder). At each step it records the oracle's action
(``env.unwrapped.oracle_action()``) as the label and executes it with probability ``beta``, else
the agent's own (argmax) action: DAgger's mixture (Ross et al. 2011; VLN-CE's schedule
:func:`dagger_beta`). ``beta = 1`` is behaviour cloning's teacher forcing.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from crl_bench.il.seq2seq import IMAGEGOAL_KEY, INSTRUCTION_KEY, LENGTH_KEY
from crl_bench.models.policy import to_image

__all__ = ["Episode", "stored", "dagger_beta", "inflection_weights", "collect_episode", "pad_batch",
           "episodes_to_state", "episodes_from_state"]


@dataclass
class Episode:
    """One collected episode: ``T`` steps of features and labels, and its goal."""

    features: torch.Tensor
    """``(T, F)`` float32 frozen visual features of the observations the agent acted on, or (a policy
    with a ``pixel_encoder``: ``scratch``) their ``(T, 3, H, W)`` uint8 frames."""
    labels: torch.Tensor
    """``(T,)`` int64 the oracle's action at each step (the imitation target)."""
    prev_actions: torch.Tensor
    """``(T,)`` int64 the action executed before each step (``num_actions`` = none, at step 0)."""
    goal: dict[str, torch.Tensor]
    """The per-episode goal (:meth:`crl_bench.il.seq2seq.Seq2SeqPolicy.embed_goal`), unbatched."""

    def __len__(self) -> int:
        return int(self.labels.shape[0])


def dagger_beta(iteration: int, base: float = 0.75) -> float:
    """VLN-CE's DAgger schedule: the probability of executing the oracle's action at iteration
    ``iteration`` (0-based) is ``base ** iteration`` (1 at the first: pure teacher forcing)."""
    if iteration < 0:
        raise ValueError(f"iteration must be >= 0, got {iteration}")
    return 0.0 if base == 0 else float(base) ** iteration


def inflection_weights(labels: torch.Tensor, weight: float = 3.2) -> torch.Tensor:
    """Per-step loss weights ``(T,)``: ``weight`` where the expert's action differs from its action
    at the previous step, else 1.

    Inflection weighting (Wijmans et al., "Embodied Question Answering in Photorealistic
    Environments with Point Cloud Perception", CVPR 2019), as VLN-CE (Krantz et al. 2020) uses it
    with coefficient 3.2 (``IL.inflection_weight_coef``): its ``IWTrajectoryDataset`` counts the
    first step of an episode as an inflection too, and so does this.
    """
    labels = labels.reshape(-1)
    changed = torch.ones_like(labels, dtype=torch.bool)
    changed[1:] = labels[1:] != labels[:-1]
    return torch.where(changed, torch.tensor(float(weight)), torch.tensor(1.0))


def stored(x: torch.Tensor) -> torch.Tensor:
    """An encoder's output as episodes keep it: float32 features, or uint8 frames as they are
    (:class:`crl_bench.il.seq2seq.RawFrames`)."""
    return x.float() if x.is_floating_point() else x


def goal_observation(obs: dict, goal_key: str | None) -> dict[str, torch.Tensor]:
    """The unbatched goal observation of a single env's ``obs``: the instruction's token ids and
    length, or the goal category (int64), or the goal image as rendered; ``{}`` without a goal."""
    if goal_key is None:
        return {}
    if goal_key == INSTRUCTION_KEY:
        return {INSTRUCTION_KEY: obs[INSTRUCTION_KEY][0].long().cpu(), LENGTH_KEY: obs[LENGTH_KEY][0].long().cpu()}
    if goal_key == IMAGEGOAL_KEY:
        return {IMAGEGOAL_KEY: obs[IMAGEGOAL_KEY][0].cpu()}
    return {goal_key: obs[goal_key][0].long().cpu()}


def episode_over(terminated, truncated) -> bool:
    """Whether a single env's step ended its episode (``terminated`` or ``truncated``, any shape)."""
    return bool(np.asarray(terminated).reshape(-1)[0]) or bool(np.asarray(truncated).reshape(-1)[0])


def _goal_of(obs: dict, goal_key: str | None, encoder) -> dict[str, torch.Tensor]:
    if goal_key == IMAGEGOAL_KEY:  # the policy takes the goal image's frozen feature
        return {IMAGEGOAL_KEY: stored(encoder(to_image(obs[IMAGEGOAL_KEY]))[0].cpu())}
    return goal_observation(obs, goal_key)


@torch.no_grad()
def collect_episode(env, episode_index: int, encoder, policy, beta: float, rng: np.random.Generator,
                    max_steps: int = 500, seed: int = 0) -> Episode:
    """Run fixed episode ``episode_index`` of a single-env task and return its imitation data.

    Args:
        env: a ``num_envs=1`` task env on its fixed episodes (``episodes="fixed"``) with an oracle.
        encoder: the frozen visual encoder (float ``(B, 3, H, W)`` in [0, 1] -> ``(B, F)``), or
            :class:`~crl_bench.il.seq2seq.RawFrames` for a policy with a ``pixel_encoder``.
        policy: the :class:`~crl_bench.il.seq2seq.Seq2SeqPolicy` acting where the coin says so
            (unused when ``beta == 1``).
        beta: probability of executing the oracle's action at each step (else the policy's).
        rng: draws the coin flips.
        max_steps: the episode is cut after this many steps.
        seed: the env's reset seed.
    """
    obs, _ = env.reset(seed=seed, options={"episode_index": int(episode_index)})
    goal_key = policy.goal
    goal = _goal_of(obs, goal_key, encoder)
    goal_embedding = None
    state = policy.initial_state(1)
    prev = policy.none_action
    feats, labels, prevs = [], [], []
    for _ in range(max_steps):
        f = encoder(to_image(obs["rgb"]))
        label = int(env.unwrapped.oracle_action()[0])
        action = label
        if beta < 1.0:  # the agent steps every time, so its state follows the executed actions
            if goal_embedding is None and goal_key is not None:
                goal_embedding = policy.embed_goal({k: v[None] for k, v in goal.items()})
            logits, state = policy.step(f, goal_embedding, torch.tensor([prev]), state)
            if rng.random() >= beta:
                action = int(logits.argmax(-1)[0])
        feats.append(f[0].cpu())
        labels.append(label)
        prevs.append(prev)
        obs, _, term, trunc, _ = env.step(action)
        prev = action
        if episode_over(term, trunc):
            break
    return Episode(stored(torch.stack(feats)), torch.tensor(labels), torch.tensor(prevs), goal)


def pad_batch(episodes: list[Episode], inflection_weight: float) -> dict[str, torch.Tensor | dict]:
    """Time-major padded tensors of a minibatch: ``features (T, B, F)`` (frames: ``(T, B, 3, H, W)``), ``labels``,
    ``prev_actions`` and ``weights`` ``(T, B)`` (weights 0 past each episode), ``lengths (B,)``
    and the stacked ``goal``."""
    lengths = torch.tensor([len(e) for e in episodes])
    t, b = int(lengths.max()), len(episodes)
    feats = torch.zeros((t, b, *episodes[0].features.shape[1:]), dtype=episodes[0].features.dtype)
    labels = torch.zeros(t, b, dtype=torch.long)
    prevs = torch.zeros(t, b, dtype=torch.long)
    weights = torch.zeros(t, b)
    for i, e in enumerate(episodes):
        n = len(e)
        feats[:n, i], labels[:n, i], prevs[:n, i] = e.features, e.labels, e.prev_actions
        weights[:n, i] = inflection_weights(e.labels, inflection_weight)
    goal = {k: torch.stack([e.goal[k] for e in episodes]) for k in episodes[0].goal}
    return {"features": feats, "labels": labels, "prev_actions": prevs, "weights": weights,
            "lengths": lengths, "goal": goal}


def episodes_to_state(episodes: list[Episode]) -> dict:
    """The episodes as concatenated tensors (for :func:`crl_bench.checkpoint.save_state`)."""
    if not episodes:
        return {"lengths": torch.zeros(0, dtype=torch.long)}
    keys = sorted(episodes[0].goal)
    return {"lengths": torch.tensor([len(e) for e in episodes]),
            "features": torch.cat([e.features for e in episodes]),
            "labels": torch.cat([e.labels for e in episodes]),
            "prev_actions": torch.cat([e.prev_actions for e in episodes]),
            "goal": {k: torch.stack([e.goal[k] for e in episodes]) for k in keys}}


def episodes_from_state(state: dict) -> list[Episode]:
    """Inverse of :func:`episodes_to_state`."""
    lengths = state["lengths"].tolist()
    out, start = [], 0
    for i, n in enumerate(lengths):
        sl = slice(start, start + n)
        out.append(Episode(state["features"][sl], state["labels"][sl], state["prev_actions"][sl],
                           {k: v[i] for k, v in state.get("goal", {}).items()}))
        start += n
    return out
