"""The trained Seq2Seq policy as a habitat-style evaluation agent, and its evaluation on a split.

:class:`Seq2SeqAgent` plugs into :func:`crl_bench.harness.evaluate.evaluate` (``reset()``,
``act(observations) -> action`` on one env's unbatched observations); :func:`evaluate_policy`
runs it on a task's fixed episodes (InstructionNav: ``val_seen`` or ``val_unseen``) and returns
the mean of the task's metrics (VLN-CE's success, SPL, nDTW, SDTW, oracle success, path length,
distance to goal) with the per-episode records.
"""

from __future__ import annotations

import numpy as np
import torch

from crl_bench.il.seq2seq import IMAGEGOAL_KEY, Seq2SeqPolicy

__all__ = ["Seq2SeqAgent", "evaluate_policy"]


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


def evaluate_policy(policy: Seq2SeqPolicy, encoder, task: str, split: str, episode_indices=None,
                    image_size: int = 64, seed: int = 0, progress: bool = False, **env_kwargs) -> tuple[dict, list]:
    """Mean metrics ``{metric: value}`` of the agent on ``split``'s fixed episodes (all, or
    ``episode_indices``), and the :class:`~crl_bench.harness.evaluate.EpisodeRecord` list.
    ``env_kwargs`` go to ``gym.make`` (e.g. ``max_episode_steps`` for a short smoke run)."""
    from crl_bench.harness.evaluate import evaluate, make_eval_env, summarize

    env = make_eval_env(task, split, image_size=image_size, **env_kwargs)
    try:
        records = evaluate(env, Seq2SeqAgent(policy, encoder), episode_indices, seed=seed, progress=progress)
    finally:
        env.close()
    return summarize(records), records
