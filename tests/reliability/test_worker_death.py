"""An env worker process that dies or hangs (``kill -9`` / ``SIGSTOP`` of one worker of a 2-env
vector env on the CPU backend): the workers are replaced and the run goes on (pretraining), or,
past ``worker_restarts``, the run stops with a named error (downstream training, through the CLI); a
hung worker is given up on after ``worker_timeout_s``, never waited for for ever. The restart step
itself (every episode in flight truncated with its last observation; a restart noticed by a call
reported by the next step) is tested on a stand-in pool, without processes.

The signals are real, to real worker processes, sent from a wrapper around ``BatchedEnv.step`` at
fixed steps so the tests are deterministic.
"""

from __future__ import annotations

import csv
import os
import signal
import time

import gymnasium as gym
import numpy as np
import torch
from gymnasium.vector import AutoresetMode, SyncVectorEnv

from crl_bench.cli import main
from crl_bench.envs.vector import BatchedEnv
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


def signal_worker_at(monkeypatch, plan: dict[int, signal.Signals], worker: int = 1) -> list[dict]:
    """Send env worker ``worker`` the signal ``plan[k]`` just before the vector env's k-th step;
    returns a list that records each (pid, step, signal) and the step's truncation and info."""
    sent: list[dict] = []
    real_step = BatchedEnv.step
    count = {"n": 0}

    def step(self, actions):
        count["n"] += 1
        if count["n"] in plan:
            pid = self._vec.pids()[worker]
            os.kill(pid, plan[count["n"]])
            if plan[count["n"]] == signal.SIGKILL:
                assert gone(pid)
            sent.append({"pid": pid, "step": count["n"], "signal": plan[count["n"]]})
        out = real_step(self, actions)
        if sent and sent[-1]["step"] == count["n"]:
            sent[-1].update(info=out[4], truncated=out[3])
        return out

    monkeypatch.setattr(BatchedEnv, "step", step)
    return sent


def test_a_killed_worker_is_replaced_and_pretraining_finishes(tmp_path, monkeypatch, capsys):
    cfg = get_profile("smoke", method="crl", num_envs=2, checkpoint_every=1)  # 2 updates of 16 steps
    sent = signal_worker_at(monkeypatch, {20: signal.SIGKILL})  # in the second rollout
    summary = run_pretraining(cfg, tmp_path, progress=False)
    assert len(sent) == 1
    assert summary["finished"] and summary["frames"] == cfg.total_frames
    assert sent[0]["info"]["workers_restarted"].all() and sent[0]["truncated"].all()  # episodes in flight truncated
    rows = list(csv.DictReader(open(tmp_path / "metrics.csv")))
    assert [int(r["update"]) for r in rows] == [1, 2] and int(rows[-1]["frames"]) == cfg.total_frames
    err = capsys.readouterr().err
    assert f"env worker 1 (pid {sent[0]['pid']}) was killed by signal SIGKILL during a step" in err
    assert "restarting the 2 env workers (restart 1 of at most 3)" in err
    assert (tmp_path / "encoder" / "manifest.json").exists()


def test_a_hung_worker_times_out_and_failures_past_the_bound_stop_downstream_training(tmp_path, monkeypatch, capsys):
    # step 5: worker 0 stops answering (SIGSTOP): replaced after worker_timeout_s=10; step 10: killed, one
    # failure more than worker_restarts=1 allows: a named error, exit 1, no traceback, nothing left running
    sent = signal_worker_at(monkeypatch, {5: signal.SIGSTOP, 10: signal.SIGKILL}, worker=0)
    t0 = time.monotonic()
    rc = main(["run", "--method", "scratch", "--task", "pointnav", "--profile", "smoke", "--out", str(tmp_path),
               "--downstream.num-envs", "2", "--downstream.worker-restarts", "1",
               "--downstream.worker-timeout-s", "10"])
    err = " ".join(capsys.readouterr().err.split())
    assert rc == 1, err
    assert [s["step"] for s in sent] == [5, 10] and time.monotonic() - t0 >= 10
    assert sent[0]["info"]["workers_restarted"].all() and sent[0]["truncated"].all()
    assert gone(sent[0]["pid"], 5)  # the stopped worker was killed, not waited for
    assert "the env workers did not answer a step within worker_timeout_s=10 s; restarting the 2 env workers" in err
    assert (f"env worker 0 (pid {sent[1]['pid']}) was killed by signal SIGKILL during a step; the env workers were "
            "already restarted 1 time(s), the most worker_restarts=1 allows, so the run stops") in err
    assert "--downstream.worker-restarts N" in err and "Traceback" not in err
    assert not (tmp_path / "cells" / "scratch" / "pointnav" / "seed0" / "cell.json").exists()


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
        return self._obs(), {"endpoint_tiles": self.t + 1}

    def step(self, action):
        self.t += 1
        return self._obs(), 0.5, False, False, {"endpoint_tiles": self.t + 1}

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
    assert torch.equal(info["final_info"]["endpoint_tiles"], last_info["endpoint_tiles"])
    assert env.worker_restarts == 0  # a stand-in counts nothing

    # a restart noticed by a call: the fresh workers answer it, the next step reports it and plays nothing
    env.step(torch.tensor([1, 1]))
    env._vec.fail_next = "call"
    assert env.call("steps").tolist() == [100, 100]
    _, _, _, trunc, info = env.step(torch.tensor([1, 1]))
    assert trunc.all() and info["workers_restarted"].all() and env.call("steps").tolist() == [100, 100]
    _, _, _, trunc, info = env.step(torch.tensor([1, 1]))
    assert not trunc.any() and "workers_restarted" not in info and env.call("steps").tolist() == [101, 101]
