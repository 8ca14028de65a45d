"""The shared navigation base of every crl-bench task: ManiSkill glue around a camera on a
kinematic body in a house.

The agent has no robot model (``robot_uids="none"``): its state is an :class:`AgentState` of
batched tensors moved by habitat's discrete actions (:mod:`crl_bench.embodiment`); a kinematic
actor without shapes carries the camera. The parts live in their own modules: which episode comes
next (:mod:`crl_bench.envs.schedule`), the goal distance fields (:mod:`crl_bench.scenes.goal_fields`),
the oracle (:mod:`crl_bench.envs.oracle`), the video frame (:mod:`crl_bench.envs.render`).
Nothing in ``step`` loops over environments in Python, so the same code runs one env on
``physx_cpu`` or hundreds on ``physx_cuda`` (a different house per sub-scene).
"""

from __future__ import annotations

import math
from functools import cached_property

import gymnasium as gym
import numpy as np
import torch
from mani_skill.envs.sapien_env import BaseEnv

from crl_bench import metrics
from crl_bench.doctor import check_rendering
from crl_bench.embodiment import ACTION_NAMES, DEFAULT_AGENT, AgentConfig, AgentState, GridBatch, step_agents
from crl_bench.envs.camera import HouseCameraMixin
from crl_bench.envs.checks import check_actions, check_env_args, unreachable
from crl_bench.envs.coverage import Coverage, HouseMaps
from crl_bench.envs.episodes import EPISODE_SETS, Episode, EpisodeSet
from crl_bench.envs.goals import GoalFieldsMixin
from crl_bench.envs.oracle import ShortestPathFollower
from crl_bench.envs.schedule import EpisodeSchedule
from crl_bench.envs.state import StateMixin
from crl_bench.scenes.furniture import CATEGORIES
from crl_bench.scenes.goal_fields import GoalFieldBatch, GoalFields, candidate_limit
from crl_bench.scenes.house import HouseConfig
from crl_bench.scenes.shading import DEFAULT_SHADER, check_shader


class Actions(gym.spaces.Discrete):
    """The six actions, a ``Discrete`` space whose samples are 0-d arrays (as a ``Box``'s samples are
    arrays), so that ManiSkill's stock ``RecordEpisode``, which batches arrays but not numpy scalars,
    records an env stepped with ``env.action_space.sample()``."""

    def sample(self, *args, **kwargs) -> np.ndarray:
        return np.asarray(super().sample(*args, **kwargs))


class NavEnv(StateMixin, GoalFieldsMixin, HouseCameraMixin, BaseEnv):
    """Base class of the crl-bench navigation tasks; subclasses define the goal and metrics.

    Args:
        split: the fixed episode set played (one of the task's ``EPISODE_SETS``: ``train``, ``val``,
            ``test`` by default), or with ``episodes="random"`` a scene split (``pretrain`` too).
        image_size: square RGB observation size in pixels.
        episodes: ``"fixed"`` uses the committed episode set of the task and split; ``"random"``
            samples start poses (and goals) in random houses of the split on every reset.
        house_indices: restrict the houses used (indices within the split).
        agent_config: the embodiment (:class:`AgentConfig`; default the task's ``DEFAULT_AGENT_CONFIG``).
        distance_range: start geodesic distance range of random episodes (default: the task's
            ``EPISODE_DISTANCE_RANGE``).
        episodes_per_house, min_steps_per_house: when a full reset may load new houses
            (:class:`~crl_bench.envs.schedule.EpisodeSchedule`; defaults 1 and 0: every reset).
        slack_reward: per-step reward of the dense shaping (default: the task's ``SLACK_REWARD``).
        torch_threads: on the CPU renderer, set torch's intra-op threads of this process to this
            (default 1: more torch threads slow lavapipe by up to 3.5x, see BENCHMARKS.md); None
            leaves them alone. Ignored on GPU.
        shader: the camera's shader pack, ``"lambert"`` (default) or ManiSkill's ``"minimal"``.
        gps_compass: also observe ``gps_compass`` (3,): the agent's position relative to the
            episode's start, in the start's frame (x forward, y left; m), and its heading relative to
            the start's (rad, [-pi, pi)): habitat's ``EpisodicGPSSensor`` and ``EpisodicCompassSensor``.
        **kwargs: passed to ManiSkill's ``BaseEnv`` (``num_envs``, ``sim_backend``, ``render_mode``).
    """

    metadata = {"render_modes": ["rgb_array", "sensors", "all"]}
    """``rgb_array``: the video frame (view beside the map); ``sensors``: the agent camera. No
    ``human`` mode: the CPU renderer cannot open a window (ManiSkill's viewer needs a display)."""
    SUPPORTED_ROBOTS = ["none"]
    SUPPORTED_OBS_MODES = ("rgb",)
    SUPPORTED_REWARD_MODES = ("dense", "none")

    TASK_NAME = "nav"
    """Short name of the task (CLI, harness, ``tasks/<name>/``)."""
    GOAL_KEY: str | None = None
    """The goal observation's key (None: no goal observation)."""
    HAS_GOAL = True
    """The task has a goal: success metrics, a shaped reward and an oracle."""
    METRICS = metrics.GOAL_METRICS
    """The episode metrics the harness reports (keys of ``info``)."""
    TABLE_ORDER = 100
    """Column order of the task in results tables (lower first)."""
    DEFAULT_SPLIT = "train"
    DEFAULT_EPISODES = "fixed"
    EPISODE_SETS: dict[str, EpisodeSet] = EPISODE_SETS
    """The task's fixed episode sets (``tasks/<task>/<name>.json``) and the scene split of each."""
    VAL_SPLIT = "val"
    """The episode set in validation houses (unseen in training): the default of ``crl-bench
    evaluate`` and what the tests run."""
    REFERENCE_PATH = "grid"
    """What an episode's ``reference_path`` holds: ``"grid"``, the turning points of the shortest
    path on the occupancy grid; ``"oracle"``, the oracle's positions (InstructionNav)."""
    SUCCESS_DISTANCE = 0.2
    ORACLE_GOAL_RADIUS: float | None = None
    """Where the oracle calls STOP (None: within ``SUCCESS_DISTANCE``)."""
    AGENT_RADIUS = 0.18
    HOUSE_CONFIG = HouseConfig()
    EPISODE_DISTANCE_RANGE = (1.0, 15.0)
    SUCCESS_REWARD = 2.5
    """Habitat's ``success_reward``: paid on the step that ends the episode in success."""
    DEFAULT_AGENT_CONFIG = DEFAULT_AGENT
    """The task's embodiment when ``agent_config`` is not given (InstructionNav: sliding, as VLN-CE)."""
    SLACK_REWARD = -0.01
    """Habitat's ``slack_reward``: paid every step (PointNav; ObjectNav and ImageNav override it)."""

    def __init__(self, *args, split: str | None = None, image_size: int = 128, episodes: str | None = None,
                 house_indices: list[int] | None = None, agent_config: AgentConfig | None = None,
                 distance_range: tuple[float, float] | None = None, episodes_per_house: int = 1,
                 min_steps_per_house: int = 0, slack_reward: float | None = None,
                 torch_threads: int | None = 1, shader: str = DEFAULT_SHADER, gps_compass: bool = False,
                 robot_uids="none", **kwargs):
        check_env_args(image_size, robot_uids, self.SUPPORTED_OBS_MODES, kwargs)  # named errors, before any work
        self.split = self.DEFAULT_SPLIT if split is None else split
        self.scene_split = self.scene_split_of(self.split)
        """The scene split the houses come from (the episode set's; else ``split`` itself)."""
        self.goal_fields = GoalFields(self.goal_cells, self.AGENT_RADIUS)
        self.schedule = EpisodeSchedule(
            type(self), self.split, self.DEFAULT_EPISODES if episodes is None else episodes, house_indices,
            self.EPISODE_DISTANCE_RANGE if distance_range is None else tuple(distance_range),
            episodes_per_house, min_steps_per_house, self.goal_fields)
        self.image_size = image_size
        self.gps_compass = bool(gps_compass)
        self.shader = check_shader(shader)
        self.agent_cfg = self.DEFAULT_AGENT_CONFIG if agent_config is None else agent_config
        self.slack_reward = self.SLACK_REWARD if slack_reward is None else float(slack_reward)
        if not math.isfinite(self.slack_reward):
            raise ValueError(f"slack_reward must be a finite number, got {slack_reward!r}")
        self.stop_ends_episode = self.HAS_GOAL
        """STOP freezes the agent and ends the episode (every goal task; ``CRL-Explore-v0`` by option)."""
        self._pending_houses: list[int] | None = None
        self.loaded_houses: list[int] = []
        self.current_episodes: list[Episode | None] = []
        self.render_seconds, self.render_count = 0.0, 0
        """Seconds spent rendering the agent camera, and renders (``render_rgb``)."""
        kwargs.setdefault("sim_config", {"spacing": 40.0, "sim_freq": 100, "control_freq": 100})
        kwargs.setdefault("render_backend", "gpu" if torch.cuda.is_available() else "cpu")
        if torch_threads is not None and kwargs["render_backend"] in ("cpu", "sapien_cpu"):
            torch.set_num_threads(torch_threads)
        try:
            super().__init__(*args, robot_uids="none", **kwargs)
        except RuntimeError:
            check_rendering()  # raises an error naming the fix when no Vulkan device exists
            raise
        self.single_action_space = Actions(len(ACTION_NAMES))
        self.action_space = (self.single_action_space if self.num_envs == 1
                             else gym.spaces.MultiDiscrete([len(ACTION_NAMES)] * self.num_envs))
        self._orig_single_action_space = self.single_action_space

    @classmethod
    def scene_split_of(cls, split: str) -> str:
        """The scene split of an episode set (a scene split is its own)."""
        return cls.EPISODE_SETS[split].scene_split if split in cls.EPISODE_SETS else split

    @classmethod
    def goal_space(cls, image_size: int) -> dict[str, gym.Space]:
        """Task hook: the goal observation's space (``{GOAL_KEY: space}``; none without a goal key)."""
        return {}

    @classmethod
    def observation_space_for(cls, image_size: int, gps_compass: bool = False) -> gym.spaces.Dict:
        """The unbatched observation space at ``image_size``, known without building the env."""
        rgb = gym.spaces.Box(0, 255, (image_size, image_size, 3), np.uint8)
        gps = {"gps_compass": gym.spaces.Box(-np.inf, np.inf, (3,), np.float32)} if gps_compass else {}
        return gym.spaces.Dict({"rgb": rgb, **cls.goal_space(image_size), **gps})

    @cached_property
    def single_observation_space(self) -> gym.spaces.Dict:
        """The declared space (:meth:`observation_space_for`), not one inferred from a sample."""
        return self.observation_space_for(self.image_size, self.gps_compass)

    @property
    def fixed_episodes(self) -> list[Episode] | None:
        """The fixed episode set the env plays (None with ``episodes="random"``)."""
        return self.schedule.fixed

    @property
    def control_mode(self) -> None:
        """No robot, so no control mode (ManiSkill's ``RecordEpisode`` writes this)."""
        return None

    # ------------------------------------------------------------------ scene
    def _load_scene(self, options: dict):
        self._build_houses(self._pending_houses or [self.schedule.house_pool[0]] * self.num_envs)
        self.grids = [house.grid(self.AGENT_RADIUS) for house in self.houses]
        self.grid_batch = GridBatch(self.grids, self.HOUSE_CONFIG.grid_resolution, self.device)
        n, h, w = self.grid_batch.shape
        self.agent_state = AgentState.zeros(n, self.device)
        self.goal_field_batch = GoalFieldBatch(self.goal_fields, self.grid_batch)
        self.start_distance = torch.ones(n, device=self.device)
        self.prev_distance = torch.zeros(n, device=self.device)
        self.start_pose = torch.zeros(n, 3, device=self.device)
        """(N, 3) the episode's start position and heading (``gps_compass`` is relative to it)."""
        self.current_episodes = [None] * n
        self.coverage = Coverage(HouseMaps(self.houses, self.grids, self.HOUSE_CONFIG.grid_resolution, list(CATEGORIES),
                                           self.device), self.agent_cfg.hfov, self.agent_cfg.forward_step)
        """The episodes' coverage so far (:mod:`crl_bench.envs.coverage`)."""
        self.trajectories: list[list[tuple[float, float]]] = [[] for _ in range(n)]
        """Per env, the positions of the episode so far (the video frame's path)."""

    # agent state, read-only views
    agent_pos = property(lambda self: self.agent_state.position, doc="(N, 2) agent positions (m).")
    agent_heading = property(lambda self: self.agent_state.heading, doc="(N,) headings (rad).")
    agent_pitch = property(lambda self: self.agent_state.pitch, doc="(N,) camera pitches (rad, + looks up).")
    path_length = property(lambda self: self.agent_state.path_length, doc="(N,) metres walked this episode.")
    called_stop = property(lambda self: self.agent_state.called_stop, doc="(N,) STOP was called.")
    last_collision = property(lambda self: self.agent_state.last_collision, doc="(N,) the last move was blocked.")

    # ------------------------------------------------------------------ reset
    def reset(self, seed=None, options=None):
        """Reset (all envs, or ``options["env_idx"]``); ``options["episode_index"]`` picks fixed
        episodes (an int, or one per reset env); otherwise the schedule draws them from its seeded
        rng (``options["new_houses"]``: a full reset loads new houses now). ``options["reset_to_env_states"]``
        restores saved states instead (:meth:`set_state_dict`); ``options["resume"]`` restores
        :attr:`pending_resume_state` (:meth:`get_resume_state`: a resumed run)."""
        options = dict(options or {})
        if options.pop("resume", False):  # back to where a run stopped (StateMixin.get_resume_state)
            return self._reset_to_resume_state(super().reset, options)
        if seed is not None:
            s = int(seed[0] if isinstance(seed, (list, tuple, np.ndarray)) else seed)
            self.schedule.seed(s)
            self._np_random, _ = gym.utils.seeding.np_random(s)  # gymnasium's env.np_random
        if "env_idx" in options:
            env_idx = [int(i) for i in torch.as_tensor(options["env_idx"]).reshape(-1).tolist()]
        else:
            env_idx = list(range(self.num_envs))
        if "reset_to_env_states" in options:
            houses = self._houses_of_state(options["reset_to_env_states"]["env_states"])
            if len(env_idx) == self.num_envs and houses is not None and houses != self.loaded_houses:
                options["reconfigure"], self._pending_houses = True, houses
        else:
            chosen = self.schedule.next_episodes(env_idx, self.num_envs, self.loaded_houses,
                                                 options.get("episode_index"), seeded=seed is not None,
                                                 new_houses=bool(options.pop("new_houses", False)))
            houses = [ep.house_index for ep in chosen]
            if len(env_idx) == self.num_envs and houses != self.loaded_houses:
                options["reconfigure"] = True
                self._pending_houses = houses
            self._chosen = dict(zip(env_idx, chosen))
        obs, info = super().reset(seed=seed, options=options)
        if "reset_to_env_states" in options:  # ManiSkill's: a reset starts an episode at step 0, whatever the state
            self._elapsed_steps[torch.as_tensor(env_idx, device=self.device)] = 0
            info["elapsed_steps"] = self._elapsed_steps.clone()
        return obs, info

    def step(self, action):
        """ManiSkill's step; an episode that STOP ended stays ended: its agent does not move, its step
        counter does not advance and its reward is 0 until the env is reset."""
        ended = self.called_stop.clone()  # set only where STOP ends the episode (``stop_ends_episode``)
        obs, reward, terminated, truncated, info = super().step(action)
        if bool(ended.any()):
            self._elapsed_steps[ended] -= 1
            info["elapsed_steps"] = self._elapsed_steps.clone()
            reward = torch.where(ended, torch.zeros_like(reward), reward)
        return obs, reward, terminated, truncated, info

    def _initialize_episode(self, env_idx: torch.Tensor, options: dict):
        idx = [int(i) for i in env_idx.tolist()]
        eps = [self._chosen[i] for i in idx]
        dev = self.device
        t = torch.as_tensor(idx, device=dev, dtype=torch.long)
        a = self.agent_state
        a.position[t] = torch.tensor([e.start_position for e in eps], device=dev, dtype=torch.float32)
        a.heading[t] = torch.tensor([e.start_heading for e in eps], device=dev, dtype=torch.float32)
        a.pitch[t], a.path_length[t], a.called_stop[t], a.last_collision[t] = 0.0, 0.0, False, False
        self.start_pose[t] = torch.cat([a.position[t], a.heading[t, None]], dim=1)
        self.coverage.reset(t)
        for i, ep in zip(idx, eps):
            self.current_episodes[i] = ep
            self.trajectories[i] = []
            if self.HAS_GOAL:
                # A random episode's start lies within the candidates' limited field: use it, and
                # load the full field once the agent walks out of it (``distance_to_goal``).
                self._set_goal_field(i, limit=candidate_limit(self.schedule.distance_range)
                                     if self.fixed_episodes is None else None)
        self._init_goals(t, eps)
        d = self.distance_to_goal()
        if self.HAS_GOAL and bool(torch.isinf(d[t]).any()):  # a hand-edited episode file
            raise unreachable([eps[k] for k in torch.isinf(d[t]).nonzero().flatten().tolist()], self.TASK_NAME)
        self.start_distance[t] = torch.clamp(d[t], min=1e-6)
        self.prev_distance[t] = d[t]
        self._after_move()

    def _init_goals(self, env_idx: torch.Tensor, episodes: list[Episode]) -> None:
        """Task hook: set per-env goal tensors for the reset envs."""

    # ------------------------------------------------------------------ dynamics
    def _step_action(self, action):
        self.schedule.count_step()
        a = check_actions(action, self.num_envs, self.device)
        prev = self.agent_pos
        step_agents(self.agent_state, a, self.agent_cfg, self.grid_batch, self.stop_ends_episode)
        self._after_move(prev)
        return a

    def _after_move(self, prev: torch.Tensor | None = None) -> None:
        """Move the camera and start its picture (:meth:`submit_render`: the rest of the step runs
        while it renders), count the move from ``prev`` (default: no move) in the coverage, extend
        the paths."""
        self._update_camera()
        self.submit_render()
        self.coverage.update(self.agent_pos if prev is None else prev, self.agent_pos, self.agent_heading)
        if self.render_mode is not None:  # the paths are only drawn (render()); skip the host copy otherwise
            for i, p in enumerate(self.agent_pos.tolist()):
                self.trajectories[i].append((p[0], p[1]))

    def get_obs(self, info: dict | None = None, unflattened: bool = False):
        obs = {"rgb": self.render_rgb()}
        obs.update(self._task_obs())
        if self.gps_compass:
            obs["gps_compass"] = self._gps_compass()
        return obs

    def _gps_compass(self) -> torch.Tensor:
        """(N, 3): position relative to the start in the start's frame, and the relative heading."""
        d = self.agent_pos - self.start_pose[:, :2]
        c, s = torch.cos(self.start_pose[:, 2]), torch.sin(self.start_pose[:, 2])
        rel = torch.remainder(self.agent_heading - self.start_pose[:, 2] + np.pi, 2 * np.pi) - np.pi
        return torch.stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1], rel], dim=-1)

    def _task_obs(self) -> dict:
        """Task hook: goal observations."""
        return {}

    def _get_obs_agent(self):
        return {}

    def evaluate(self) -> dict:
        lim = math.inf if self.agent_cfg.max_tilt is None else np.deg2rad(self.agent_cfg.max_tilt) - 1e-4
        info = {**self.coverage.metrics(),
                "blocked": self.last_collision.clone(),  # the last MOVE_FORWARD hit a wall or object
                "pitch_at_limit": self.agent_pitch.abs() >= lim}
        if not self.HAS_GOAL:
            return info
        d = self.distance_to_goal()
        succ = metrics.success(self.called_stop, d, self.SUCCESS_DISTANCE)
        info.update(success=succ, fail=self.called_stop & ~succ, distance_to_goal=d,
                    spl=metrics.spl(succ, self.start_distance, self.path_length),
                    softspl=metrics.softspl(d, self.start_distance, self.path_length),
                    path_length=self.path_length.clone(), start_distance=self.start_distance.clone())
        return info

    def compute_dense_reward(self, obs, action, info: dict):
        """Habitat's shaping (``NavRLEnv.get_reward``): the decrease in geodesic distance, plus
        ``SUCCESS_REWARD`` on success, plus ``slack_reward`` every step."""
        if not self.HAS_GOAL:
            return torch.zeros(self.num_envs, device=self.device)
        d = info["distance_to_goal"]
        reward = (self.prev_distance - d) + self.SUCCESS_REWARD * info["success"].float() + self.slack_reward
        self.prev_distance = d.clone()
        return reward

    def compute_normalized_dense_reward(self, obs, action, info: dict):
        return self.compute_dense_reward(obs, action, info)

    def oracle_action(self, max_lookahead: int = 3) -> torch.Tensor:
        """Per env, the next action on the geodesic shortest path (:class:`ShortestPathFollower`)."""
        return ShortestPathFollower(self, max_lookahead).get_next_action()

    # ------------------------------------------------------------------ goals (task hooks)
    @classmethod
    def sample_goal(cls, house, grid, rng) -> dict | None:
        """Task hook: draw a goal in a house (used by episode generation); None to retry."""
        raise NotImplementedError

    @classmethod
    def goal_cells(cls, house, grid, goal: dict) -> np.ndarray:
        """Task hook: the grid cells (K, 2) the geodesic distance to the goal is measured to."""
        raise NotImplementedError

    @classmethod
    def finish_episode(cls, house, grid, episode: Episode, rng) -> Episode | None:
        """Task hook: accept (and complete) a drawn episode, or None to draw another (fixed sets
        and random episodes alike)."""
        return episode

    @classmethod
    def write_derived_files(cls, split: str, episodes: list[Episode]) -> list:
        """Task hook: write the files derived from a freshly written episode set; their paths."""
        return []
