"""Which house and episode each env plays next: the episode schedule of a navigation task.

Two modes: ``fixed`` replays the committed episode set of a task and split
(``tasks/<task>/<split>.json``); ``random`` draws start poses (and goals) in random houses of the
split. Loading a house costs ~0.5 s on CPU, so a full reset draws new houses only every
``episodes_per_house`` resets *and* once the env has stepped ``min_steps_per_house`` times in its
houses (habitat keeps a scene for >= 10,000 steps, ``MAX_SCENE_REPEAT_STEPS``); partial resets
(``env_idx``) never change houses. An explicit ``episode_index`` or a seed always loads the
chosen episodes' houses.
"""

from __future__ import annotations

import numpy as np

from crl_bench.envs.episodes import Episode, load_episodes
from crl_bench.scenes.goal_fields import GoalFields
from crl_bench.scenes.house import SPLIT_SIZES, SPLITS, generate_house

MODES = ("fixed", "random")


class EpisodeSchedule:
    """The house and episode schedule the env asks for its next episodes.

    Args:
        task: the env class (its ``TASK_NAME``, ``HAS_GOAL``, ``HOUSE_CONFIG``, ``AGENT_RADIUS`` and
            ``sample_goal`` draw random episodes).
        split: scene split.
        mode: ``"fixed"`` or ``"random"``.
        house_indices: restrict the houses used (indices within the split).
        distance_range: start geodesic distance range of random episodes.
        episodes_per_house, min_steps_per_house: when full resets may change houses (module doc).
        fields: the task's goal distance fields (start candidates of random episodes).
    """

    def __init__(self, task, split: str, mode: str, house_indices: list[int] | None,
                 distance_range: tuple[float, float], episodes_per_house: int, min_steps_per_house: int,
                 fields: GoalFields):
        sets = task.EPISODE_SETS
        valid = SPLITS + tuple(name for name in sets if name not in SPLITS)
        if split not in valid:
            raise ValueError(f"unknown split {split!r}; valid splits: {', '.join(valid)}")
        if mode not in MODES:
            raise ValueError(f"unknown episodes mode {mode!r}; valid: 'fixed', 'random'")
        if mode == "fixed" and split not in sets:
            raise ValueError(f"the {split} split has no fixed episode set of {task.TASK_NAME} (its sets: "
                             f"{', '.join(sets)}); use episodes='random'")
        if len(distance_range) != 2 or not 0 <= distance_range[0] < distance_range[1]:
            raise ValueError(f"distance_range must be (lo, hi) with 0 <= lo < hi, got {distance_range!r}")
        if not isinstance(episodes_per_house, int) or episodes_per_house < 1:
            raise ValueError(f"episodes_per_house must be an int >= 1, got {episodes_per_house!r}")
        if not isinstance(min_steps_per_house, int) or min_steps_per_house < 0:
            raise ValueError(f"min_steps_per_house must be an int >= 0, got {min_steps_per_house!r}")
        self.task, self.split, self.mode, self.fields = task, split, mode, fields
        self.scene_split = task.scene_split_of(split)
        """The scene split of the houses (:meth:`NavEnv.scene_split_of`)."""
        self.distance_range = tuple(distance_range)
        self.episodes_per_house = episodes_per_house
        self.min_steps_per_house = min_steps_per_house
        self.fixed: list[Episode] | None = None
        """The fixed episode set (None in random mode)."""
        if mode == "fixed":
            self.fixed = load_episodes(task.TASK_NAME, split)
            if house_indices is not None:
                self.fixed = [e for e in self.fixed if e.house_index in set(house_indices)]
            if not self.fixed:
                raise ValueError(f"no episodes of {task.TASK_NAME}/{split} in houses {house_indices}")
        n_houses = SPLIT_SIZES[self.scene_split]
        self.house_pool = (sorted({e.house_index for e in self.fixed}) if self.fixed is not None
                           else list(house_indices if house_indices is not None else range(n_houses)))
        """House indices (within the scene split) the schedule draws from."""
        for h in self.house_pool:
            if not 0 <= h < n_houses:
                raise ValueError(f"house index {h} out of range for split {split!r} (0..{n_houses - 1})")
        self.resets_in_house = 0
        self.steps_in_house = 0
        self.rng = np.random.default_rng(0)

    def seed(self, seed: int) -> None:
        """Restart the draws from ``seed``."""
        self.rng = np.random.default_rng(int(seed))

    def count_step(self) -> None:
        """Count one env step in the current houses."""
        self.steps_in_house += 1

    def next_episodes(self, env_idx: list[int], num_envs: int, loaded_houses: list[int],
                      episode_index=None, seeded: bool = False, new_houses: bool = False) -> list[Episode]:
        """The episodes of the reset envs ``env_idx`` (of ``num_envs``): fixed ones by
        ``episode_index`` (an int, or one per env), else drawn. ``loaded_houses`` are the houses in
        the scene now; a full reset may change them (module doc; ``new_houses`` forces it), a
        partial one may not."""
        full = len(env_idx) == num_envs
        self.resets_in_house += 1
        house_done = self.resets_in_house >= self.episodes_per_house and self.steps_in_house >= self.min_steps_per_house
        new_houses = full and (new_houses or house_done or not loaded_houses or episode_index is not None or seeded)
        if new_houses:
            self.resets_in_house = 0
            self.steps_in_house = 0
        if episode_index is not None:
            return self._fixed_episodes(env_idx, episode_index, loaded_houses, new_houses)
        out = []
        for i in env_idx:
            house = (int(self.rng.choice(self.house_pool)) if new_houses or not loaded_houses else loaded_houses[i])
            if self.fixed is not None:
                cands = [e for e in self.fixed if e.house_index == house]
                out.append(cands[int(self.rng.integers(len(cands)))])
            else:
                out.append(self.random_episode(house))
        return out

    def _fixed_episodes(self, env_idx, episode_index, loaded_houses, new_houses: bool) -> list[Episode]:
        if self.fixed is None:
            raise ValueError("episode_index needs episodes='fixed'")
        idx = np.atleast_1d(np.asarray(episode_index)).tolist()
        if len(idx) == 1 and len(env_idx) > 1:
            idx = [idx[0] + k for k in range(len(env_idx))]
        if len(idx) != len(env_idx):
            raise ValueError(f"episode_index has {len(idx)} entries for {len(env_idx)} envs")
        for k in idx:
            if not 0 <= k < len(self.fixed):
                raise ValueError(f"episode_index {k} out of range (0..{len(self.fixed) - 1})")
        eps = [self.fixed[k] for k in idx]
        if not new_houses:
            for i, ep in zip(env_idx, eps):
                if ep.house_index != loaded_houses[i]:
                    raise ValueError("a partial reset cannot change the house of an env")
        return eps

    def random_episode(self, house_index: int) -> Episode:
        """A start pose (and goal) drawn at random in a house: the ``random`` mode."""
        task = self.task
        house = generate_house(self.scene_split, house_index, task.HOUSE_CONFIG)
        grid = house.grid(task.AGENT_RADIUS)
        for _ in range(100):
            goal = task.sample_goal(house, grid, self.rng) if task.HAS_GOAL else {}
            if goal is None:
                continue
            cand, dists = self.fields.start_candidates(house, grid, goal if task.HAS_GOAL else None,
                                                       self.distance_range)
            if len(cand) == 0:
                continue
            k = int(self.rng.integers(len(cand)))
            xy = grid.to_world(cand[k])
            episode = task.finish_episode(house, grid, Episode(
                f"{task.TASK_NAME}-{self.split}-{house_index:04d}-random", task.TASK_NAME, self.split, house_index,
                (float(xy[0]), float(xy[1])), float(self.rng.uniform(-np.pi, np.pi)), goal, float(dists[k]), []),
                self.rng)
            if episode is not None:
                return episode
        raise RuntimeError(f"could not sample an episode in house {self.split}/{house_index}")

    def rotation_period(self, max_episode_steps: int) -> int:
        """Batch steps between forced house changes where partial resets cannot change houses (one
        ``physx_cuda`` env of many sub-scenes): ``max(min_steps_per_house, episodes_per_house *
        max_episode_steps)``, the schedule's own period when every episode runs to its step limit."""
        return max(self.min_steps_per_house, self.episodes_per_house * int(max_episode_steps))

    def state_dict(self) -> dict:
        """The schedule's counters and rng state (restored by :meth:`load_state_dict`)."""
        return {"resets_in_house": self.resets_in_house, "steps_in_house": self.steps_in_house,
                "rng": self.rng.bit_generator.state}

    def load_state_dict(self, state: dict) -> None:
        """Restore what :meth:`state_dict` returned."""
        self.resets_in_house = int(state["resets_in_house"])
        self.steps_in_house = int(state["steps_in_house"])
        self.rng.bit_generator.state = state["rng"]
