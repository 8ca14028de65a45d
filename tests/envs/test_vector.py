"""crl_bench.envs.vector: batched envs with same-step auto-reset on both backends.

Fast tests drive the two conversion paths (gymnasium SAME_STEP over numpy envs, ManiSkill's
``ManiSkillVectorEnv`` over batched tensors, the GPU backend's path) with a fake batched env; the
real-env tests use a 2-process ``explore`` vector env and an in-process 1-env ``pointnav`` one.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium.vector import AutoresetMode, SyncVectorEnv
from gymnasium.vector.utils import batch_space
from mani_skill.utils.wrappers.gymnasium import CPUGymWrapper
from mani_skill.vector.wrappers.gymnasium import ManiSkillVectorEnv
from tolerance import elementwise_atol

from crl_bench.embodiment import MOVE_FORWARD, STOP
from crl_bench.envs.vector import BatchedEnv, make_vector_env
from crl_bench.metrics import COVERAGE_METRICS


# ---------------------------------------------------------------------------- fake env
class FakeNav(gym.Env):
    """A ManiSkill-like batched torch env: STOP terminates, ``horizon`` steps truncate.

    Pixels encode (episode count, step) so tests can tell final from reset observations.
    """

    metadata = {"render_modes": []}  # its own: ManiSkillVectorEnv updates the env's metadata in place

    def __init__(self, num_envs: int = 3, horizon: int = 4):
        self.num_envs, self.horizon = num_envs, horizon
        self.device, self.reconfiguration_freq, self.gpu_sim_enabled = torch.device("cpu"), 0, False
        self.single_observation_space = gym.spaces.Dict(
            rgb=gym.spaces.Box(0, 255, (2, 2, 3), np.uint8), goal=gym.spaces.Box(-np.inf, np.inf, (2,), np.float32))
        self.single_action_space = gym.spaces.Discrete(6)
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self.elapsed_steps = torch.zeros(num_envs, dtype=torch.int32)
        self.episodes = torch.zeros(num_envs, dtype=torch.long)
        self.stopped = torch.zeros(num_envs, dtype=torch.bool)

    def _obs(self):
        val = (10 * self.episodes + self.elapsed_steps).to(torch.uint8)
        return {"rgb": val[:, None, None, None].expand(-1, 2, 2, 3).clone(),
                "goal": torch.stack([self.episodes.float(), self.elapsed_steps.float()], dim=1)}

    def _info(self):
        return {"elapsed_steps": self.elapsed_steps.clone(), "success": self.stopped.clone(),
                "spl": self.stopped.float() * 0.5, "endpoint_tiles": self.elapsed_steps.long() + 1}

    def reset(self, seed=None, options=None):
        idx = torch.as_tensor((options or {}).get("env_idx", torch.arange(self.num_envs))).long()
        self.elapsed_steps[idx] = 0
        self.episodes[idx] += 1
        self.stopped[idx] = False
        return self._obs(), self._info() | {"reconfigure": False}

    def step(self, action):
        a = torch.as_tensor(np.asarray(action)).reshape(-1)
        self.elapsed_steps += 1
        self.stopped |= a == STOP
        return (self._obs(), a.float(), self.stopped.clone(), self.elapsed_steps >= self.horizon, self._info())


def fake_batched(kind: str) -> BatchedEnv:
    if kind == "maniskill":
        return BatchedEnv(ManiSkillVectorEnv(FakeNav(3)), "maniskill", "fake")
    vec = SyncVectorEnv([lambda: CPUGymWrapper(FakeNav(1)) for _ in range(3)],
                        autoreset_mode=AutoresetMode.SAME_STEP)
    return BatchedEnv(vec, "gymnasium", "fake")


@pytest.mark.parametrize("kind", ["gymnasium", "maniskill"])
def test_conversion_with_fake_env(kind):
    env = fake_batched(kind)
    obs, _ = env.reset(seed=0)
    assert obs["rgb"].shape == (3, 2, 2, 3) and obs["rgb"].dtype == torch.uint8
    # env 0 stops at its 2nd step, the others truncate at step 4
    for t in range(1, 5):
        obs, reward, term, trunc, info = env.step(torch.tensor([STOP if t == 2 else MOVE_FORWARD, 1, 3]))
        assert reward.dtype == torch.float32 and reward.tolist() == [0.0 if t == 2 else 1.0, 1.0, 3.0]
        assert term.dtype == torch.bool and trunc.dtype == torch.bool
        done = info["done_mask"]
        assert torch.equal(done, term | trunc)
        ep = info["episode"]
        assert set(ep) == {"success", "spl", "endpoint_tiles", "episode_len", "return"}
        for i in torch.nonzero(done).flatten().tolist():
            assert info["final_obs"]["goal"][i, 1] == (2 if i == 0 else 4)  # the last step of the episode
            assert obs["goal"][i, 1] == 0 and info["elapsed_steps"][i] == 0  # already the next episode
        for i in torch.nonzero(~done).flatten().tolist():
            assert torch.equal(info["final_obs"]["rgb"][i], obs["rgb"][i])
        if t == 2:
            assert done.tolist() == [True, False, False] and term[0] and not trunc[0]
            assert ep["success"][0] == 1 and ep["spl"][0] == 0.5 and ep["episode_len"][0] == 2 and ep["return"][0] == 1
            assert ep["endpoint_tiles"][0] == 3
        if t == 4:
            assert done.tolist() == [False, True, True] and trunc[1:].all() and not term.any()
            assert ep["success"][1:].tolist() == [0, 0] and ep["episode_len"][1:].tolist() == [4, 4]
            assert ep["return"][1:].tolist() == [4, 12]
    assert obs["goal"][0].tolist() == [2, 2]  # env 0 is 2 steps into its 2nd episode
    with pytest.raises(ValueError, match="shape"):
        env.step(torch.zeros(2, dtype=torch.long))
    with pytest.raises(ValueError, match="integers"):
        env.step(torch.zeros(3))
    with pytest.raises(ValueError, match=r"\[0, 5\]"):
        env.step(torch.tensor([0, 6, 1]))
    env.close()
    env.close()


def test_a_worker_env_that_fails_to_build_names_its_error():
    with pytest.raises(ValueError, match="unknown split"):
        make_vector_env("explore", 2, backend="cpu", split="nope", image_size=32)


def test_make_vector_env_errors():
    with pytest.raises(ValueError, match="num_envs"):
        make_vector_env("explore", 0)
    with pytest.raises(ValueError, match="valid tasks"):
        make_vector_env("nosuchtask", 2)
    with pytest.raises(ValueError, match="auto, cpu, gpu"):
        make_vector_env("explore", 2, backend="tpu")
    with pytest.raises(ValueError, match="sim_backend"):
        make_vector_env("explore", 2, sim_backend="physx_cuda")
    if not torch.cuda.is_available():
        with pytest.raises(RuntimeError, match="CUDA"):
            make_vector_env("explore", 2, backend="gpu")


# ---------------------------------------------------------------------------- real envs
@pytest.fixture(scope="module")
def explore2():
    env = make_vector_env("explore", 2, backend="cpu", image_size=64, max_episode_steps=10)
    yield env
    env.close()


@pytest.fixture(scope="module")
def pointnav1():
    env = make_vector_env("pointnav", 1, backend="cpu", split="val", image_size=64)
    yield env
    env.close()


def test_processes_reset_and_seeding(explore2):
    assert explore2.num_envs == 2 and explore2.device == torch.device("cpu")
    assert explore2.single_action_space == gym.spaces.Discrete(6)
    assert isinstance(explore2, gym.vector.VectorEnv) and explore2.metadata["autoreset_mode"] == AutoresetMode.SAME_STEP
    assert explore2.observation_space == batch_space(explore2.single_observation_space, 2)
    a, info = explore2.reset(seed=7)
    assert info["elapsed_steps"].tolist() == [0, 0]
    assert set(a) == {"rgb"} and a["rgb"].shape == (2, 64, 64, 3) and a["rgb"].dtype == torch.uint8
    assert a["rgb"].float().std() > 1.0
    assert not torch.equal(a["rgb"][0], a["rgb"][1]), "workers seeded seed+i must differ"
    assert torch.equal(explore2.call("render_rgb"), a["rgb"])
    b, _ = explore2.reset(seed=7)
    assert torch.equal(a["rgb"], b["rgb"])


def test_processes_truncate_and_autoreset(explore2):
    explore2.reset(seed=3)
    gen = torch.Generator().manual_seed(0)
    for t in range(1, 26):
        obs, reward, term, trunc, info = explore2.step(torch.randint(0, 6, (2,), generator=gen))
        assert obs["rgb"].shape == (2, 64, 64, 3) and reward.shape == (2,) and not term.any()
        assert trunc.tolist() == [t % 10 == 0] * 2, "max_episode_steps=10 must truncate (not terminate)"
        assert torch.equal(info["done_mask"], trunc) and torch.equal(info["_final_obs"], trunc)
        assert torch.equal(info["_episode"], trunc) and torch.equal(info["_final_info"], trunc)
        assert info["elapsed_steps"].tolist() == [t % 10] * 2  # 0: reset in the same step
        if t % 10 == 0:
            ep = info["episode"]
            assert "success" not in ep and ep["episode_len"].tolist() == [10, 10]
            assert (ep["endpoint_tiles"] >= 1).all()
            # explore's dense reward is coverage: 0.1 per tile after the start tile
            # float32 sum of 10 rewards of 0.1 x new tiles: one rounding a step at the return's scale
            assert torch.allclose(ep["return"].float(), 0.1 * (ep["endpoint_tiles"].float() - 1), rtol=0,
                                  atol=elementwise_atol(2 * 10, max(float(ep["return"].abs().max()), 1.0)))
            assert info["final_obs"]["rgb"].shape == (2, 64, 64, 3)
            assert not torch.equal(info["final_obs"]["rgb"], obs["rgb"])
        else:
            assert torch.equal(info["final_obs"]["rgb"], obs["rgb"])
    with pytest.raises(ValueError, match="shape"):
        explore2.step(torch.zeros(1, dtype=torch.long))


def test_in_process_stop_terminates(pointnav1):
    assert pointnav1.num_envs == 1
    first, _ = pointnav1.reset(seed=0)
    assert first["rgb"].shape == (1, 64, 64, 3) and first["pointgoal_with_gps_compass"].shape == (1, 2)
    oracle = pointnav1.call("oracle_action")
    assert oracle.shape == (1,) and 0 <= int(oracle[0]) < 6
    obs, reward, term, trunc, info = pointnav1.step(torch.tensor([STOP]))
    assert term.tolist() == [True] and trunc.tolist() == [False] and info["done_mask"].tolist() == [True]
    ep = info["episode"]
    assert set(ep) == {"success", "spl", "softspl", "distance_to_goal", *COVERAGE_METRICS, "episode_len", "return"}
    assert ep["success"][0] == 0 and ep["spl"][0] == 0 and ep["episode_len"][0] == 1 and ep["distance_to_goal"][0] > 0
    # exact: STOP left the agent where it started, so the same computation on the same state
    assert torch.equal(info["final_obs"]["pointgoal_with_gps_compass"], first["pointgoal_with_gps_compass"])
    assert info["elapsed_steps"].tolist() == [0]
    assert not torch.equal(obs["pointgoal_with_gps_compass"], first["pointgoal_with_gps_compass"])


def _worker_gc_probe(queue):
    import gc

    from crl_bench.envs.vector import make_worker_env

    env = make_worker_env("CRL-Explore-v0", {"split": "val", "image_size": 32})
    env.reset(seed=0)
    queue.put(gc.get_freeze_count())
    env.close()


def test_worker_env_freezes_long_lived_objects():
    """A worker's full gc.collect (ManiSkill runs one per house load) skips the imported modules."""
    import multiprocessing as mp

    ctx = mp.get_context("forkserver")
    queue = ctx.Queue()
    proc = ctx.Process(target=_worker_gc_probe, args=(queue,))
    proc.start()
    frozen = queue.get(timeout=300)
    proc.join(timeout=60)
    assert frozen > 100_000  # torch, mani_skill, sapien, crl_bench... are in the permanent generation


def test_house_rotation_of_the_gpu_path_runs_on_the_cpu_backend():
    """The GPU path's forced rotation, on a 1-env ManiSkill env on physx_cpu (the same code path)."""
    env = make_vector_env("explore", 1, seed=0, backend="cpu", rotate_every=4, split="pretrain", image_size=32,
                          max_episode_steps=50)
    try:
        base = env._vec.unwrapped
        houses = [list(base.loaded_houses)]
        for step in range(1, 9):
            _, _, term, trunc, info = env.step(torch.tensor([MOVE_FORWARD]))
            rotated = step % 4 == 0
            assert bool(info["done_mask"][0]) == rotated and bool(trunc[0]) == rotated and not bool(term[0])
            if rotated:
                ep = info["episode"]
                assert float(ep["episode_len"][0]) == 4 and float(ep["endpoint_tiles"][0]) >= 1
                houses.append(list(base.loaded_houses))
        assert len(houses) == 3 and houses[0] != houses[1] != houses[2]  # new houses at every rotation
    finally:
        env.close()
    with pytest.raises(ValueError, match="rotate_every is for the GPU path"):
        make_vector_env("explore", 2, backend="cpu", rotate_every=4)
