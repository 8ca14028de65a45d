"""The trained Seq2Seq policy as a habitat-style evaluation agent.

:class:`Seq2SeqAgent` has the agent interface of :func:`crl_bench.harness.evaluate.evaluate`
(``reset()``, ``act(observations) -> action`` on one env's unbatched observations); the harness
(:mod:`crl_bench.harness.imitation`) runs it on a task's fixed episodes.
"""

from __future__ import annotations

import numpy as np
import torch

from crl_bench.il.seq2seq import IMAGEGOAL_KEY, Seq2SeqPolicy

__all__ = ["Seq2SeqAgent"]


class Seq2SeqAgent:
    """Acts with the argmax of a :class:`Seq2SeqPolicy` over a frozen encoder's features."""

    def __init__(self, policy: Seq2SeqPolicy, encoder):
        self.policy, self.encoder = policy.eval(), encoder.eval()
        self.reset()

    def reset(self) -> None:
        """Forget the episode (recurrent state, previous action, goal)."""
        self.state = self.policy.initial_state(1)
        self.prev = self.policy.none_action
        self.goal_embedding = None

    def _features(self, image: np.ndarray) -> torch.Tensor:
        return self.encoder(torch.as_tensor(np.asarray(image))[None].permute(0, 3, 1, 2).float() / 255.0)

    @torch.no_grad()
    def act(self, observations: dict) -> int:
        """The action for one env's unbatched observations (``rgb`` (H, W, 3) and the goal)."""
        goal_key = self.policy.goal
        if self.goal_embedding is None and goal_key is not None:
            if goal_key == IMAGEGOAL_KEY:
                goal = {goal_key: self._features(observations[goal_key])}
            else:
                goal = {k: torch.as_tensor(np.asarray(v))[None] for k, v in observations.items() if k != "rgb"}
            self.goal_embedding = self.policy.embed_goal(goal)
        logits, self.state = self.policy.step(self._features(observations["rgb"]), self.goal_embedding,
                                              torch.tensor([self.prev]), self.state)
        self.prev = int(logits.argmax(-1)[0])
        return self.prev
