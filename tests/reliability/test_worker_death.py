"""An env worker process that dies or hangs (``kill -9`` / ``SIGSTOP`` of one worker of a 2-env
vector env on the CPU backend): the workers are replaced and the run goes on, or, past
``worker_restarts``, the run stops with a named error; a hung worker is given up on after
``worker_timeout_s``, never waited for for ever.

The kills are real signals to real worker processes, sent from a wrapper around
``BatchedEnv.step`` at a fixed step so the tests are deterministic.
"""

from __future__ import annotations

import csv
import os
import signal
import time

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium.vector import AutoresetMode, SyncVectorEnv

from crl_bench.cli import main
from crl_bench.envs.vector import BatchedEnv, EnvWorkerError, make_vector_env
from crl_bench.envs.workers import WorkersRestarted
from crl_bench.pretrain import run_pretraining
from crl_bench.profiles import get_profile


def gone(pid: int, timeout: float = 30.0) -> bool:
    """Wait until process ``pid`` has exited (reaped or a zombie); True if it did in ``timeout`` s."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        try:
            with open(f"/proc/{pid}/stat") as f:
                if f.read().rsplit(")", 1)[1].split()[0] in ("Z", "X"):
                    return True
        except FileNotFoundError:
            return True
        time.sleep(0.05)
    return False


def kill_worker_at(monkeypatch, steps: set[int], worker: int = 1) -> list[dict]:
    """SIGKILL env worker ``worker`` just before the vector env's steps numbered in ``steps``;
    returns a list that records each kill (pid, step) and the info of the step that followed."""
    kills: list[dict] = []
    real_step = BatchedEnv.step
    count = {"n": 0}

    def step(self, actions):
        count["n"] += 1
        if count["n"] in steps:
            pid = self._vec.pids()[worker]
            os.kill(pid, signal.SIGKILL)
            assert gone(pid)
            kills.append({"pid": pid, "step": count["n"]})
        out = real_step(self, actions)
        if kills and kills[-1]["step"] == count["n"]:
            kills[-1]["info"] = out[4]
            kills[-1]["truncated"] = out[3]
        return out

    monkeypatch.setattr(BatchedEnv, "step", step)
    return kills


def test_a_killed_worker_is_replaced_and_pretraining_finishes(tmp_path, monkeypatch, capsys):
    cfg = get_profile("smoke", method="crl", num_envs=2, total_frames=96, checkpoint_every=1)  # 3 updates
    kills = kill_worker_at(monkeypatch, {20})  # in the second rollout
    summary = run_pretraining(cfg, tmp_path, progress=False)
    assert len(kills) == 1
    assert summary["finished"] and summary["frames"] == cfg.total_frames
    info = kills[0]["info"]
    assert info["workers_restarted"].all() and kills[0]["truncated"].all()  # the episodes in flight ended truncated
    rows = list(csv.DictReader(open(tmp_path / "metrics.csv")))
    assert [int(r["update"]) for r in rows] == [1, 2, 3] and int(rows[-1]["frames"]) == cfg.total_frames
    err = capsys.readouterr().err
    assert f"env worker 1 (pid {kills[0]['pid']}) was killed by signal SIGKILL during a step" in err
    assert "restarting the 2 env workers (restart 1 of at most 3)" in err
    assert (tmp_path / "encoder" / "manifest.json").exists()


def test_worker_deaths_past_the_bound_stop_downstream_training_with_a_named_error(tmp_path, monkeypatch, capsys):
    kills = kill_worker_at(monkeypatch, {5, 10}, worker=0)  # the second death is one more than allowed
    rc = main(["run", "--method", "scratch", "--task", "pointnav", "--profile", "smoke", "--out", str(tmp_path),
               "--downstream.num-envs", "2", "--downstream.worker-restarts", "1"])
    err = capsys.readouterr().err
    assert rc == 1, err
    assert len(kills) == 2
    assert f"env worker 0 (pid {kills[1]['pid']}) was killed by signal SIGKILL" in err
    assert "already restarted 1 time(s), the most worker_restarts=1 allows, so the run stops" in err
    assert "--downstream.worker-restarts N" in err and "Traceback" not in err
    assert not (tmp_path / "cells" / "scratch" / "pointnav" / "seed0" / "cell.json").exists()


def test_a_hung_worker_is_given_up_on_after_the_timeout_and_replaced():
    envs = make_vector_env("explore", 2, backend="cpu", split="val", image_size=32, max_episode_steps=50,
                           worker_restarts=1, worker_timeout_s=10)
    try:
        envs.reset(seed=0)
        for _ in range(3):
            last, *_ = envs.step(torch.tensor([1, 2]))
        first = envs._vec.pids()
        os.kill(first[1], signal.SIGSTOP)  # alive but silent
        t0 = time.monotonic()
        obs, reward, term, trunc, info = envs.step(torch.tensor([1, 1]))
        assert time.monotonic() - t0 >= 10
        assert trunc.all() and not term.any() and info["done_mask"].all() and info["workers_restarted"].all()
        assert torch.equal(info["final_obs"]["rgb"], last["rgb"])  # the episodes' last observations
        assert (reward == 0).all()
        assert envs.worker_restarts == 1 and gone(first[1], 5) and not set(envs._vec.pids()) & set(first)
        _, _, _, trunc, info = envs.step(torch.tensor([1, 1]))  # the fresh workers step on
        assert not trunc.any() and "workers_restarted" not in info

        # one failure more than worker_restarts=1: a named error at once, not a hang
        second = envs._vec.pids()
        os.kill(second[0], signal.SIGKILL)
        assert gone(second[0])
        t0 = time.monotonic()
        with pytest.raises(EnvWorkerError, match=r"env worker 0 \(pid \d+\) was killed by signal SIGKILL during a step"
                           r"; the env workers were already restarted 1 time\(s\)"):
            envs.step(torch.tensor([1, 1]))
        assert time.monotonic() - t0 < 60
        assert gone(second[1], 5)  # the other worker was killed too: nothing is left running
    finally:
        envs.close()


# ------------------------------------------------------------------ the restart step, without processes
class _Counter(gym.Env):
    """A 1-env numpy env whose pixels are its step count and whose info counts tiles (= steps + 1)."""

    metadata = {"autoreset_mode": AutoresetMode.SAME_STEP}
    observation_space = gym.spaces.Dict(rgb=gym.spaces.Box(0, 255, (2, 2, 3), np.uint8))
    action_space = gym.spaces.Discrete(6)

    def __init__(self):
        self.t = 0

    def _obs(self):
        return {"rgb": np.full((2, 2, 3), self.t, np.uint8)}

    def reset(self, *, seed=None, options=None):
        self.t = 100 if seed is not None and seed >= 99 else 0  # the pool seeds env i with 99 + i
        return self._obs(), {"tiles_visited": self.t + 1}

    def step(self, action):
        self.t += 1
        return self._obs(), 0.5, False, False, {"tiles_visited": self.t + 1}

    def steps(self):
        return self.t


class _FlakyPool:
    """A :class:`~crl_bench.envs.workers.WorkerPool` stand-in whose workers are 'replaced' on demand:
    the next step or call then raises WorkersRestarted with a fresh reset (seed 99)."""

    def __init__(self, n: int):
        self.vec = SyncVectorEnv([_Counter] * n, autoreset_mode=AutoresetMode.SAME_STEP)
        self.num_envs, self.metadata = n, dict(self.vec.metadata)
        self.single_observation_space, self.single_action_space = _Counter.observation_space, _Counter.action_space
        self.fail_next: str | None = None

    def _maybe_fail(self, what: str):
        if self.fail_next == what:
            self.fail_next = None
            raise WorkersRestarted(f"an env worker died during {what}", *self.vec.reset(seed=99))

    def reset(self, **kw):
        return self.vec.reset(**kw)

    def step(self, actions):
        self._maybe_fail("step")
        return self.vec.step(actions)

    def call(self, name, *args, **kwargs):
        self._maybe_fail("call")
        return self.vec.call(name, *args, **kwargs)

    def close(self):
        self.vec.close()


def test_the_restart_step_truncates_every_episode_in_flight_with_its_last_observation():
    env = BatchedEnv(_FlakyPool(2), "gymnasium", "fake")
    env.reset(seed=0)
    env.step(torch.tensor([1, 1]))
    last, _, _, _, last_info = env.step(torch.tensor([1, 1]))
    env._vec.fail_next = "step"
    obs, reward, term, trunc, info = env.step(torch.tensor([1, 1]))
    assert trunc.all() and not term.any() and (reward == 0).all() and info["workers_restarted"].all()
    assert torch.equal(info["final_obs"]["rgb"], last["rgb"]) and (obs["rgb"] == 100).all()  # the fresh reset
    assert info["episode"]["episode_len"].tolist() == [2, 2]  # the steps played, not the restart step
    assert torch.equal(info["final_info"]["tiles_visited"], last_info["tiles_visited"])
    assert env.worker_restarts == 0  # a stand-in counts nothing

    # a restart noticed by a call: the fresh workers answer it, the next step reports it and plays nothing
    env.step(torch.tensor([1, 1]))
    env._vec.fail_next = "call"
    assert env.call("steps").tolist() == [100, 100]
    _, _, _, trunc, info = env.step(torch.tensor([1, 1]))
    assert trunc.all() and info["workers_restarted"].all() and env.call("steps").tolist() == [100, 100]
    _, _, _, trunc, info = env.step(torch.tensor([1, 1]))
    assert not trunc.any() and "workers_restarted" not in info and env.call("steps").tolist() == [101, 101]
