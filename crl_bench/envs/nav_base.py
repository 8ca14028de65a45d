"""The shared navigation base of every crl-bench task: a camera on a kinematic body in a house.

The agent has no robot model (``robot_uids="none"``): its state is a batched tensor of planar
positions, headings and camera pitches, moved by habitat's discrete actions with collision against
the house's occupancy grid. A kinematic actor without shapes carries the camera. Nothing in
``step`` loops over environments in Python, so the same code runs one env on ``physx_cpu`` or
hundreds on ``physx_cuda`` (a different house per sub-scene).

Actions (habitat): 0 STOP, 1 MOVE_FORWARD, 2 TURN_LEFT, 3 TURN_RIGHT, 4 LOOK_UP, 5 LOOK_DOWN.
Moves that would leave the navigable area do not happen (no sliding, as habitat's ObjectNav).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import gymnasium as gym
import numpy as np
import sapien
import torch
from mani_skill.envs.sapien_env import BaseEnv
from mani_skill.sensors.camera import CameraConfig
from mani_skill.utils.structs.pose import Pose

from crl_bench import metrics
from crl_bench.doctor import check_rendering
from crl_bench.envs.episodes import Episode, load_episodes
from crl_bench.scenes.build import build_house_actor
from crl_bench.scenes.house import SPLIT_SIZES, SPLITS, HouseConfig, generate_house
from crl_bench.scenes.shading import DEFAULT_SHADER, check_shader, draws_atlas, shader_config, use_shader

STOP, MOVE_FORWARD, TURN_LEFT, TURN_RIGHT, LOOK_UP, LOOK_DOWN = range(6)
ACTION_NAMES = ("STOP", "MOVE_FORWARD", "TURN_LEFT", "TURN_RIGHT", "LOOK_UP", "LOOK_DOWN")


def random_point_goal(grid, rng) -> dict:
    """A goal at the centre of a uniformly drawn navigable cell (PointNav and ImageNav)."""
    cells = np.argwhere(grid.nav)
    xy = grid.to_world(cells[rng.integers(len(cells))])
    return {"position": [round(float(xy[0]), 3), round(float(xy[1]), 3)]}


def point_goal_cells(grid, goal: dict) -> np.ndarray:
    """The single grid cell (1, 2) of a goal position."""
    return grid.to_cell(np.asarray(goal["position"]))[None, :]


def _put_bounded(cache: dict, key: tuple, value, limit: int = 32):
    """Store ``value`` under ``key`` in a house cache; first, if more than ``limit`` entries of
    the same kind (``key[0]``) are held, drop them all (point goals rarely repeat). Returns ``value``."""
    same = [k for k in cache if k[0] == key[0]]
    if len(same) > limit:
        for k in same:
            del cache[k]
    cache[key] = value
    return value


@dataclass(frozen=True)
class AgentConfig:
    """The embodiment shared by every task (habitat's ObjectNav MP3D settings where they exist)."""

    forward_step: float = 0.25
    """MOVE_FORWARD distance (m)."""
    turn_angle: float = 30.0
    """TURN_LEFT/RIGHT angle (degrees)."""
    tilt_angle: float = 10.0
    """LOOK_UP/DOWN angle (degrees; the paper's text, the authors' code used 30)."""
    max_tilt: float = 30.0
    """Camera pitch is clipped to +-max_tilt degrees."""
    camera_height: float = 0.88
    """Camera height above the floor (m)."""
    hfov: float = 79.0
    """Horizontal field of view (degrees)."""
    collision_samples: int = 5
    """Points checked along each forward step for collision."""


class NavEnv(BaseEnv):
    """Base class of the crl-bench navigation tasks; subclasses define the goal and metrics.

    Args:
        split: scene split (``pretrain``, ``train``, ``val``, ``test``).
        image_size: square RGB observation size in pixels.
        episodes: ``"fixed"`` uses the committed episode set of the task and split; ``"random"``
            samples start poses (and goals) in random houses of the split on every reset.
        house_indices: restrict the houses used (indices within the split).
        agent_config: the embodiment (:class:`AgentConfig`).
        distance_range: start geodesic distance range of ``episodes="random"`` episodes (default:
            the task's ``EPISODE_DISTANCE_RANGE``).
        episodes_per_house: draw a new house only every this many full resets (loading a house
            costs ~0.5 s on CPU; short downstream episodes should share houses). Explicit
            ``episode_index`` resets always load the episode's house.
        min_steps_per_house: also wait until the env has stepped this many times in its house
            before loading another, so the loading cost stays amortised when a policy learns to
            end episodes after a step or two (default 0: count episodes only).
        slack_reward: per-step reward of the dense shaping (default: the task's ``SLACK_REWARD``).
        torch_threads: on the CPU renderer, set torch's intra-op threads of this process to this
            (default 1: more torch threads slow lavapipe by up to 3.5x, see BENCHMARKS.md); None
            leaves them alone. Ignored on GPU.
        shader: the camera's shader pack, ``"lambert"`` (default) or ManiSkill's ``"minimal"``
            (:mod:`crl_bench.scenes.shading`).
        **kwargs: passed to ManiSkill's ``BaseEnv`` (``num_envs``, ``sim_backend``, ...).
    """

    SUPPORTED_ROBOTS = ["none"]
    SUPPORTED_OBS_MODES = ("rgb",)
    SUPPORTED_REWARD_MODES = ("dense", "none")

    TASK_NAME = "nav"
    DEFAULT_SPLIT = "train"
    SUCCESS_DISTANCE = 0.2
    AGENT_RADIUS = 0.18
    HOUSE_CONFIG = HouseConfig()
    EPISODE_DISTANCE_RANGE = (1.0, 15.0)
    HAS_GOAL = True
    DEFAULT_EPISODES = "fixed"
    SUCCESS_REWARD = 2.5
    """Habitat's ``success_reward``: paid on the step that ends the episode in success."""
    SLACK_REWARD = -0.01
    """Habitat's ``slack_reward``: paid every step (habitat's PointNav configs; ObjectNav and ImageNav
    override it)."""

    def __init__(self, *args, split: str | None = None, image_size: int = 128, episodes: str | None = None,
                 house_indices: list[int] | None = None, agent_config: AgentConfig = AgentConfig(),
                 distance_range: tuple[float, float] | None = None, episodes_per_house: int = 1,
                 min_steps_per_house: int = 0, slack_reward: float | None = None,
                 torch_threads: int | None = 1, shader: str = DEFAULT_SHADER,
                 robot_uids="none", **kwargs):
        split = self.DEFAULT_SPLIT if split is None else split
        episodes = self.DEFAULT_EPISODES if episodes is None else episodes
        if split not in SPLITS:
            raise ValueError(f"unknown split {split!r}; valid splits: {', '.join(SPLITS)}")
        if episodes not in ("fixed", "random"):
            raise ValueError(f"unknown episodes mode {episodes!r}; valid: 'fixed', 'random'")
        if episodes == "fixed" and split == "pretrain":
            raise ValueError("the pretrain split has no fixed episode set; use episodes='random'")
        if not isinstance(image_size, int) or not 16 <= image_size <= 1024:
            raise ValueError(f"image_size must be an int in [16, 1024], got {image_size!r}")
        if robot_uids not in ("none", None):
            raise ValueError(f"crl-bench tasks have no robot; robot_uids must be 'none', got {robot_uids!r}")
        sim_backend = kwargs.get("sim_backend", "auto")
        if kwargs.get("num_envs", 1) > 1 and sim_backend in ("cpu", "physx_cpu"):
            raise ValueError(
                f"num_envs={kwargs['num_envs']} needs the GPU backend (sim_backend='physx_cuda'); on "
                "physx_cpu run one env per process and vectorise with crl_bench.envs.make_vector_env")
        self.split = split
        self.distance_range = tuple(distance_range) if distance_range is not None else self.EPISODE_DISTANCE_RANGE
        if len(self.distance_range) != 2 or not 0 <= self.distance_range[0] < self.distance_range[1]:
            raise ValueError(f"distance_range must be (lo, hi) with 0 <= lo < hi, got {distance_range!r}")
        self.image_size = image_size
        self.shader = check_shader(shader)
        self.episode_mode = episodes
        self.agent_cfg = agent_config
        self._fixed: list[Episode] | None = None
        if episodes == "fixed":
            self._fixed = load_episodes(self.TASK_NAME, split)
            if house_indices is not None:
                self._fixed = [e for e in self._fixed if e.house_index in set(house_indices)]
            if not self._fixed:
                raise ValueError(f"no episodes of {self.TASK_NAME}/{split} in houses {house_indices}")
        self._house_pool = (sorted({e.house_index for e in self._fixed}) if self._fixed is not None
                            else list(house_indices if house_indices is not None else range(SPLIT_SIZES[split])))
        for h in self._house_pool:
            if not 0 <= h < SPLIT_SIZES[split]:
                raise ValueError(f"house index {h} out of range for split {split!r} (0..{SPLIT_SIZES[split] - 1})")
        if not isinstance(episodes_per_house, int) or episodes_per_house < 1:
            raise ValueError(f"episodes_per_house must be an int >= 1, got {episodes_per_house!r}")
        if not isinstance(min_steps_per_house, int) or min_steps_per_house < 0:
            raise ValueError(f"min_steps_per_house must be an int >= 0, got {min_steps_per_house!r}")
        self.episodes_per_house = episodes_per_house
        self.min_steps_per_house = min_steps_per_house
        self.slack_reward = self.SLACK_REWARD if slack_reward is None else float(slack_reward)
        self.stop_ends_episode = self.HAS_GOAL
        """STOP freezes the agent and ends the episode (every goal task; ``CRL-Explore-v0`` by option)."""
        if not math.isfinite(self.slack_reward):
            raise ValueError(f"slack_reward must be a finite number, got {slack_reward!r}")
        self._resets_in_house = 0
        self._steps_in_house = 0
        self._pending_houses: list[int] | None = None
        self.loaded_houses: list[int] = []
        self._ep_rng = np.random.default_rng(0)
        self.current_episodes: list[Episode | None] = []
        kwargs.setdefault("sim_config", {"spacing": 40.0, "sim_freq": 100, "control_freq": 100})
        kwargs.setdefault("render_backend", "gpu" if torch.cuda.is_available() else "cpu")
        if torch_threads is not None and kwargs["render_backend"] in ("cpu", "sapien_cpu"):
            torch.set_num_threads(torch_threads)
        try:
            super().__init__(*args, robot_uids="none", **kwargs)
        except RuntimeError:
            check_rendering()  # raises an error naming the fix when no Vulkan device exists
            raise
        self.single_action_space = gym.spaces.Discrete(len(ACTION_NAMES))
        self.action_space = (self.single_action_space if self.num_envs == 1
                             else gym.spaces.MultiDiscrete([len(ACTION_NAMES)] * self.num_envs))
        self._orig_single_action_space = self.single_action_space

    # ------------------------------------------------------------------ scene
    def _load_scene(self, options: dict):
        houses = self._pending_houses or [self._house_pool[0]] * self.num_envs
        self._render_cache = None  # a new scene: the last frame no longer applies
        self.loaded_houses = list(houses)
        self.houses = [generate_house(self.split, h, self.HOUSE_CONFIG) for h in houses]
        for i, house in enumerate(self.houses):
            build_house_actor(self.scene, house, i if self.num_envs > 1 else None, name=f"house-{i}",
                              atlas=draws_atlas(self.shader))
        mount = self.scene.create_actor_builder()
        mount.initial_pose = sapien.Pose()
        self.camera_mount = mount.build_kinematic("camera_mount")
        grids = [house.grid(self.AGENT_RADIUS) for house in self.houses]
        hmax = max(g.nav.shape[0] for g in grids)
        wmax = max(g.nav.shape[1] for g in grids)
        nav = np.zeros((self.num_envs, hmax, wmax), dtype=bool)
        for i, g in enumerate(grids):
            nav[i, : g.nav.shape[0], : g.nav.shape[1]] = g.nav
        self.grids = grids
        self.nav_tensor = torch.as_tensor(nav, device=self.device)
        self.grid_res = self.HOUSE_CONFIG.grid_resolution
        n, dev = self.num_envs, self.device
        self.agent_pos = torch.zeros(n, 2, device=dev)
        self.agent_heading = torch.zeros(n, device=dev)
        self.agent_pitch = torch.zeros(n, device=dev)
        self.dist_field = torch.full((n, hmax, wmax), float("inf"), device=dev)
        self._limited_fields: set[int] = set()  # envs whose dist_field stops at _candidate_limit()
        self.start_distance = torch.ones(n, device=dev)
        self.path_length = torch.zeros(n, device=dev)
        self.called_stop = torch.zeros(n, dtype=torch.bool, device=dev)
        self.last_collision = torch.zeros(n, dtype=torch.bool, device=dev)
        self.prev_distance = torch.zeros(n, device=dev)
        self.current_episodes = [None] * n
        tiles = int(np.ceil(max(hmax, wmax) * self.grid_res / 0.1)) + 2
        self.visited = torch.zeros(n, tiles, tiles, dtype=torch.bool, device=dev)

    def _load_lighting(self, options: dict):
        self.scene.set_ambient_light(list(self.houses[0].ambient))

    @property
    def _default_sensor_configs(self):
        s = self.image_size
        return [CameraConfig("rgb", pose=sapien.Pose(), width=s, height=s, fov=np.deg2rad(self.agent_cfg.hfov),
                             near=0.05, far=30.0, mount=self.camera_mount, shader_config=shader_config(self.shader))]

    def _setup_sensors(self, options: dict):
        use_shader(self.shader)  # SAPIEN's shader settings are global: set them right before the camera is made
        super()._setup_sensors(options)

    @property
    def _default_human_render_camera_configs(self):
        return []

    # ------------------------------------------------------------------ reset
    def reset(self, seed=None, options=None):
        """Reset (all envs, or ``options["env_idx"]``); ``options["episode_index"]`` picks fixed
        episodes (an int, or one per reset env); otherwise episodes are drawn from the seeded rng."""
        options = dict(options or {})
        if seed is not None:
            s = seed[0] if isinstance(seed, (list, tuple, np.ndarray)) else seed
            self._ep_rng = np.random.default_rng(int(s))
        if "env_idx" in options:
            env_idx = [int(i) for i in torch.as_tensor(options["env_idx"]).reshape(-1).tolist()]
        else:
            env_idx = list(range(self.num_envs))
        full = len(env_idx) == self.num_envs
        self._resets_in_house += 1
        house_done = (self._resets_in_house >= self.episodes_per_house
                      and self._steps_in_house >= self.min_steps_per_house)
        new_houses = full and (house_done or not self.loaded_houses
                               or options.get("episode_index") is not None or seed is not None)
        if new_houses:
            self._resets_in_house = 0
            self._steps_in_house = 0
        chosen = self._choose_episodes(env_idx, options.get("episode_index"), allow_new_houses=new_houses)
        if full:
            houses = [ep.house_index for ep in chosen]
            if houses != self.loaded_houses:
                options["reconfigure"] = True
                self._pending_houses = houses
        self._chosen = dict(zip(env_idx, chosen))
        return super().reset(seed=seed, options=options)

    def _choose_episodes(self, env_idx, episode_index, allow_new_houses: bool) -> list[Episode]:
        if episode_index is not None:
            if self._fixed is None:
                raise ValueError("episode_index needs episodes='fixed'")
            idx = np.atleast_1d(np.asarray(episode_index)).tolist()
            if len(idx) == 1 and len(env_idx) > 1:
                idx = [idx[0] + k for k in range(len(env_idx))]
            if len(idx) != len(env_idx):
                raise ValueError(f"episode_index has {len(idx)} entries for {len(env_idx)} envs")
            for k in idx:
                if not 0 <= k < len(self._fixed):
                    raise ValueError(f"episode_index {k} out of range (0..{len(self._fixed) - 1})")
            eps = [self._fixed[k] for k in idx]
            if not allow_new_houses:
                for i, ep in zip(env_idx, eps):
                    if ep.house_index != self.loaded_houses[i]:
                        raise ValueError("a partial reset cannot change the house of an env")
            return eps
        out = []
        for i in env_idx:
            house = (int(self._ep_rng.choice(self._house_pool)) if allow_new_houses or not self.loaded_houses
                     else self.loaded_houses[i])
            if self._fixed is not None:
                cands = [e for e in self._fixed if e.house_index == house]
                out.append(cands[int(self._ep_rng.integers(len(cands)))])
            else:
                out.append(self._random_episode(house))
        return out

    def _random_episode(self, house_index: int) -> Episode:
        """A start pose (and goal) drawn at random in a house: the ``episodes='random'`` mode."""
        house = generate_house(self.split, house_index, self.HOUSE_CONFIG)
        grid = house.grid(self.AGENT_RADIUS)
        for _ in range(100):
            goal = self.sample_goal(house, grid, self._ep_rng) if self.HAS_GOAL else {}
            if goal is None:
                continue
            cand, dists = self._start_candidates(house, grid, goal)
            if len(cand) == 0:
                continue
            k = int(self._ep_rng.integers(len(cand)))
            xy = grid.to_world(cand[k])
            return Episode(f"{self.TASK_NAME}-{self.split}-{house_index:04d}-random", self.TASK_NAME, self.split,
                           house_index, (float(xy[0]), float(xy[1])), float(self._ep_rng.uniform(-np.pi, np.pi)),
                           goal, float(dists[k]), [])
        raise RuntimeError(f"could not sample an episode in house {self.split}/{house_index}")

    def _start_candidates(self, house, grid, goal: dict) -> tuple[np.ndarray, np.ndarray]:
        """Navigable cells (K, 2) whose geodesic distance to the goal lies in ``distance_range``, and
        those distances; cached per house, goal and range (ObjectNav's goals repeat per house)."""
        key = ("start_candidates", self.AGENT_RADIUS, self.distance_range, repr(sorted(goal.items())))
        if key in house.cache:
            return house.cache[key]
        nav_key = ("nav_cells", self.AGENT_RADIUS)
        if nav_key not in house.cache:
            house.cache[nav_key] = np.argwhere(grid.nav)
        nav_cells = house.cache[nav_key]
        if not self.HAS_GOAL:
            return nav_cells, np.zeros(len(nav_cells))
        field = self.goal_distance_field(house, grid, goal, limit=self._candidate_limit())
        dists = field[nav_cells[:, 0], nav_cells[:, 1]]
        lo, hi = self.distance_range
        ok = np.isfinite(dists) & (dists >= lo) & (dists <= hi)
        return _put_bounded(house.cache, key, (nav_cells[ok], dists[ok]))

    def _initialize_episode(self, env_idx: torch.Tensor, options: dict):
        idx = [int(i) for i in env_idx.tolist()]
        eps = [self._chosen[i] for i in idx]
        dev = self.device
        t = torch.as_tensor(idx, device=dev, dtype=torch.long)
        self.agent_pos[t] = torch.tensor([e.start_position for e in eps], device=dev, dtype=torch.float32)
        self.agent_heading[t] = torch.tensor([e.start_heading for e in eps], device=dev, dtype=torch.float32)
        self.agent_pitch[t] = 0.0
        self.path_length[t] = 0.0
        self.called_stop[t] = False
        self.last_collision[t] = False
        self.visited[t] = False
        for i, ep in zip(idx, eps):
            self.current_episodes[i] = ep
            if self.HAS_GOAL:
                # A random episode's start lies within the candidates' limited field: use it, and
                # load the full field once the agent walks out of it (``_distance_to_goal``).
                self._set_goal_field(i, limit=self._candidate_limit() if self._fixed is None else None)
        self._init_goals(t, eps)
        d = self._distance_to_goal()
        self.start_distance[t] = torch.clamp(d[t], min=1e-6)
        self.prev_distance[t] = d[t]
        self._mark_visited()
        self._update_camera()

    def goal_distance_field(self, house, grid, goal: dict, limit: float | None = None) -> np.ndarray:
        """Geodesic distance to a goal from every cell, cached per house and goal (ObjectNav's goals
        are categories, so episodes in a house share a few fields; Dijkstra costs 3-5 ms).

        With ``limit``, cells farther than ``limit`` may be ``inf`` (the search stops there; the
        finite values are exact); the full field is returned instead when it is cached.
        """
        key = self._field_key(goal)
        if key in house.cache:  # ~0.2 MB a field
            return house.cache[key]
        if limit is None:
            return _put_bounded(house.cache, key, grid.distance_field(self.goal_cells(house, grid, goal)))
        lkey = ("limited_distance_field", self.AGENT_RADIUS, float(limit), key[2])
        if lkey not in house.cache:
            _put_bounded(house.cache, lkey, grid.distance_field(self.goal_cells(house, grid, goal), limit=limit))
        return house.cache[lkey]

    def _candidate_limit(self) -> float:
        """Where the search for random starts may stop: just past ``distance_range``'s upper end
        (the margin keeps every cell whose float32 distance rounds to <= the end)."""
        return float(self.distance_range[1]) * (1 + 1e-6)

    def _field_key(self, goal: dict) -> tuple:
        return ("distance_field", self.AGENT_RADIUS, repr(sorted(goal.items())))

    def _set_goal_field(self, i: int, limit: float | None = None) -> None:
        """Copy the distance field of env ``i``'s current goal into ``dist_field`` (limited to
        ``limit`` unless the full one is cached) and remember whether it is limited."""
        house, goal = self.houses[i], self.current_episodes[i].goal
        field = self.goal_distance_field(house, self.grids[i], goal, limit=limit)
        self.dist_field[i] = float("inf")
        self.dist_field[i, : field.shape[0], : field.shape[1]] = torch.as_tensor(field, device=self.device)
        if field is house.cache.get(self._field_key(goal)):
            self._limited_fields.discard(i)
        else:
            self._limited_fields.add(i)

    def _load_full_fields(self, envs) -> None:
        """Replace the limited goal fields of ``envs`` by full ones."""
        for i in envs:
            self._set_goal_field(i)

    def _init_goals(self, env_idx: torch.Tensor, episodes: list[Episode]) -> None:
        """Task hook: set per-env goal tensors for the reset envs."""

    # ------------------------------------------------------------------ dynamics
    def _step_action(self, action):
        self._steps_in_house += 1
        a = torch.as_tensor(np.asarray(action) if not torch.is_tensor(action) else action, device=self.device)
        a = a.reshape(-1).long()
        if a.numel() != self.num_envs:
            raise ValueError(f"expected {self.num_envs} action(s), got shape {tuple(a.shape)}")
        if torch.any((a < 0) | (a >= len(ACTION_NAMES))):
            raise ValueError(f"actions must be integers in [0, {len(ACTION_NAMES) - 1}] "
                             f"({', '.join(ACTION_NAMES)}), got {a.tolist()}")
        cfg = self.agent_cfg
        if not hasattr(self, "_turn_table"):  # per-action heading / pitch increments (radians)
            t, p = np.deg2rad(cfg.turn_angle), np.deg2rad(cfg.tilt_angle)
            self._turn_table = torch.tensor([0.0, 0.0, t, -t, 0.0, 0.0], device=self.device, dtype=torch.float32)
            self._tilt_table = torch.tensor([0.0, 0.0, 0.0, 0.0, p, -p], device=self.device, dtype=torch.float32)
        active = ~self.called_stop
        fwd = (a == MOVE_FORWARD) & active
        ok = torch.ones_like(fwd)
        if bool(fwd.any()):  # one host sync; skips the collision check on turn-only steps
            target = self.agent_pos + cfg.forward_step * torch.stack(
                [torch.cos(self.agent_heading), torch.sin(self.agent_heading)], dim=-1)
            ok = self._segment_free(self.agent_pos, target)
            move = fwd & ok
            new_pos = torch.where(move[:, None], target, self.agent_pos)
            self.path_length += torch.linalg.norm(new_pos - self.agent_pos, dim=-1)
            self.agent_pos = new_pos
        live = active.float()
        turn = self._turn_table[a] * live
        wrapped = torch.remainder(self.agent_heading + turn + np.pi, 2 * np.pi) - np.pi
        self.agent_heading = torch.where(turn != 0, wrapped, self.agent_heading)  # no drift when not turning
        lim = np.deg2rad(cfg.max_tilt)
        self.agent_pitch = torch.clamp(self.agent_pitch + self._tilt_table[a] * live, -lim, lim)
        if self.stop_ends_episode:
            self.called_stop |= (a == STOP)
        self.last_collision = fwd & ~ok
        self._mark_visited()
        self._update_camera()
        return a

    def _segment_free(self, start: torch.Tensor, end: torch.Tensor) -> torch.Tensor:
        """True per env where every sample on the segment start->end is navigable."""
        return self._segment_free_many(start[:, None, :], end[:, None, :])[:, 0]

    def _navigable(self, pts: torch.Tensor) -> torch.Tensor:
        """Navigability of world points (N, K, 2) in each env's grid."""
        n, h, w = self.nav_tensor.shape
        ix = torch.floor(pts[..., 0] / self.grid_res).long()
        iy = torch.floor(pts[..., 1] / self.grid_res).long()
        inside = (ix >= 0) & (iy >= 0) & (ix < w) & (iy < h)
        env = torch.arange(n, device=self.device)[:, None].expand_as(ix)
        val = self.nav_tensor[env, iy.clamp(0, h - 1), ix.clamp(0, w - 1)]
        return val & inside

    def _lookup(self, field: torch.Tensor, xy: torch.Tensor) -> torch.Tensor:
        """Value of a per-env grid field (N, H, W) at positions (N, 2) (nearest cell)."""
        return self._lookup_many(field, xy[:, None, :])[:, 0]

    def _distance_to_goal(self) -> torch.Tensor:
        d = self._lookup(self.dist_field, self.agent_pos)
        if self._limited_fields:  # an agent beyond its limited field: load the full field
            far = [i for i in torch.isinf(d).nonzero().flatten().tolist() if i in self._limited_fields]  # one sync
            if far:
                self._load_full_fields(far)
                d = self._lookup(self.dist_field, self.agent_pos)
        return d

    def _mark_visited(self) -> None:
        tiles = metrics.tile_index(self.agent_pos).clamp(0, self.visited.shape[1] - 1)
        self.visited[torch.arange(self.num_envs, device=self.device), tiles[:, 1], tiles[:, 0]] = True

    def camera_pose(self, pos: torch.Tensor, heading: torch.Tensor, pitch: torch.Tensor) -> Pose:
        """Batched camera pose (SAPIEN camera frame: x forward, y left, z up)."""
        cz, sz = torch.cos(heading / 2), torch.sin(heading / 2)
        cy, sy = torch.cos(-pitch / 2), torch.sin(-pitch / 2)
        q = torch.stack([cz * cy, -sz * sy, cz * sy, sz * cy], dim=-1)
        p = torch.cat([pos, torch.full_like(pos[:, :1], self.agent_cfg.camera_height)], dim=-1)
        return Pose.create_from_pq(p=p, q=q)

    def _update_camera(self, pose: Pose | None = None) -> None:
        pose = pose if pose is not None else self.camera_pose(self.agent_pos, self.agent_heading, self.agent_pitch)
        self.camera_mount.set_pose(pose)
        self._camera_raw_pose = pose.raw_pose.clone()
        if self.gpu_sim_enabled:
            self.scene._gpu_apply_all()

    # ------------------------------------------------------------------ obs / info / reward
    def render_rgb(self) -> torch.Tensor:
        """Render the agent camera of every env: (N, H, W, 3) uint8 (time added to ``render_seconds``,
        renders counted in ``render_count``).

        The scenes are static, so when no camera moved since the last render (STOP, a forward
        step blocked by a wall) the last frame is returned again instead of rendering it anew.
        """
        pose = getattr(self, "_camera_raw_pose", None)
        cache = getattr(self, "_render_cache", None)
        if pose is not None and cache is not None and cache[0].shape == pose.shape and torch.equal(cache[0], pose):
            return cache[1].clone()
        t = time.perf_counter()
        rgb = self._get_obs_sensor_data()["rgb"]["rgb"]
        self.render_seconds = getattr(self, "render_seconds", 0.0) + time.perf_counter() - t
        self.render_count = getattr(self, "render_count", 0) + 1
        self._render_cache = (pose.clone(), rgb.clone()) if pose is not None else None
        return rgb

    def get_obs(self, info: dict | None = None, unflattened: bool = False):
        if info is None:
            info = self.get_info()
        obs = {"rgb": self.render_rgb()}
        obs.update(self._task_obs())
        return obs

    def _task_obs(self) -> dict:
        """Task hook: goal observations."""
        return {}

    def _get_obs_agent(self):
        return {}

    def get_state_dict(self):
        return {"position": self.agent_pos.clone(), "heading": self.agent_heading.clone(),
                "pitch": self.agent_pitch.clone()}

    def set_state_dict(self, state: dict, env_idx=None):
        idx = slice(None) if env_idx is None else torch.as_tensor(env_idx, device=self.device)
        self.agent_pos[idx] = torch.as_tensor(state["position"], device=self.device, dtype=torch.float32)
        self.agent_heading[idx] = torch.as_tensor(state["heading"], device=self.device, dtype=torch.float32)
        self.agent_pitch[idx] = torch.as_tensor(state["pitch"], device=self.device, dtype=torch.float32)
        self._update_camera()

    def evaluate(self) -> dict:
        lim = np.deg2rad(self.agent_cfg.max_tilt) - 1e-4
        info = {"tiles_visited": self.visited.flatten(1).sum(dim=1),
                "blocked": self.last_collision.clone(),  # the last MOVE_FORWARD hit a wall or object
                "pitch_at_limit": self.agent_pitch.abs() >= lim}
        if not self.HAS_GOAL:
            return info
        d = self._distance_to_goal()
        succ = metrics.success(self.called_stop, d, self.SUCCESS_DISTANCE)
        info.update(
            success=succ,
            fail=self.called_stop & ~succ,
            distance_to_goal=d,
            spl=metrics.spl(succ, self.start_distance, self.path_length),
            softspl=metrics.softspl(d, self.start_distance, self.path_length),
            path_length=self.path_length.clone(),
            start_distance=self.start_distance.clone(),
        )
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

    # ------------------------------------------------------------------ oracle
    def oracle_action(self, max_lookahead: int = 3) -> torch.Tensor:
        """Per env, the next action on the geodesic shortest path; STOP once within success distance.

        Considers the 360/turn_angle headings reachable by turning and the collision-free forward
        steps along them; picks the heading whose step lowers the geodesic distance most, and turns
        towards it or moves. Where no single step makes progress (at corners and door jambs it
        searches sequences of up to ``max_lookahead`` steps and heads along the best one's first.
        """
        if not self.HAS_GOAL:
            raise ValueError(f"{self.TASK_NAME} has no goal, so no oracle")
        cfg = self.agent_cfg
        n_dirs = int(round(360.0 / cfg.turn_angle))
        k = torch.arange(n_dirs, device=self.device)
        turns = torch.where(k <= n_dirs // 2, k, k - n_dirs)  # +: left turns, -: right turns
        heads = self.agent_heading[:, None] + turns[None, :] * np.deg2rad(cfg.turn_angle)
        step = cfg.forward_step * torch.stack([torch.cos(heads), torch.sin(heads)], dim=-1)  # (N, D, 2)
        n = self.num_envs
        self._load_full_fields(sorted(self._limited_fields))  # the lookahead may leave a limited field
        d = self._distance_to_goal()
        # best[i, j]: lowest distance reachable by a sequence of steps starting along heading j
        best = torch.full((n, n_dirs), float("inf"), device=self.device)
        pos = self.agent_pos[:, None, :].expand(n, n_dirs, 2)  # frontier, first heading index = column
        first = torch.arange(n_dirs, device=self.device)[None, :].expand(n, n_dirs)
        pos, first = pos + step, first
        alive = self._segment_free_many(self.agent_pos[:, None, :].expand(n, n_dirs, 2), pos)
        for depth in range(max_lookahead):
            val = self._lookup_many(self.dist_field, pos).masked_fill(~alive, float("inf"))
            best = best.scatter_reduce(1, first, val, reduce="amin")
            progressed = (best.min(dim=1).values < d - 1e-4)
            if depth == max_lookahead - 1 or bool(progressed.all()):
                break
            # expand every frontier node along every heading
            m = pos.shape[1]
            nxt = pos[:, :, None, :] + step[:, None, :, :]  # (N, M, D, 2)
            ok = alive[:, :, None] & self._segment_free_many(
                pos[:, :, None, :].expand(n, m, n_dirs, 2).reshape(n, m * n_dirs, 2), nxt.reshape(n, m * n_dirs, 2)
            ).reshape(n, m, n_dirs)
            pos = nxt.reshape(n, m * n_dirs, 2)
            first = first[:, :, None].expand(n, m, n_dirs).reshape(n, m * n_dirs)
            alive = ok.reshape(n, m * n_dirs)
        score = best + 1e-3 * turns.abs()[None, :].float()  # prefer fewer turns among equals
        j = torch.argmin(score, dim=1)
        best_turn = turns[j]
        best_val = best[torch.arange(n, device=self.device), j]
        action = torch.where(best_turn > 0, TURN_LEFT, TURN_RIGHT)
        action = torch.where(best_turn == 0, torch.full_like(action, MOVE_FORWARD), action)
        near = d < self.SUCCESS_DISTANCE
        stuck = ~(best_val < d - 1e-4)
        action = torch.where(near & (stuck | (d < self.SUCCESS_DISTANCE - 0.05)), torch.full_like(action, STOP),
                             action)
        # level the camera before anything else
        action = torch.where(self.agent_pitch > 1e-3, torch.full_like(action, LOOK_DOWN), action)
        action = torch.where(self.agent_pitch < -1e-3, torch.full_like(action, LOOK_UP), action)
        return action

    def _segment_free_many(self, start: torch.Tensor, end: torch.Tensor) -> torch.Tensor:
        """:meth:`_segment_free` for (N, M, 2) segments."""
        n, m, _ = start.shape
        k = self.agent_cfg.collision_samples
        ts = torch.linspace(0.0, 1.0, k + 1, device=self.device)[1:]
        pts = start[:, :, None, :] + ts[None, None, :, None] * (end - start)[:, :, None, :]
        return self._navigable(pts.reshape(n, m * k, 2)).reshape(n, m, k).all(dim=2)

    def _lookup_many(self, field: torch.Tensor, xy: torch.Tensor) -> torch.Tensor:
        """:meth:`_lookup` for (N, M, 2) positions."""
        n, h, w = field.shape
        ix = torch.floor(xy[..., 0] / self.grid_res).long().clamp(0, w - 1)
        iy = torch.floor(xy[..., 1] / self.grid_res).long().clamp(0, h - 1)
        env = torch.arange(n, device=self.device)[:, None].expand_as(ix)
        return field[env, iy, ix]

    # ------------------------------------------------------------------ goals (task hooks)
    @classmethod
    def sample_goal(cls, house, grid, rng) -> dict | None:
        """Task hook: draw a goal in a house (used by episode generation); None to retry."""
        raise NotImplementedError

    @classmethod
    def goal_cells(cls, house, grid, goal: dict) -> np.ndarray:
        """Task hook: the grid cells (K, 2) the geodesic distance to the goal is measured to."""
        raise NotImplementedError
