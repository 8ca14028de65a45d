"""Tests for crl_bench.rl.storage.RolloutStorage on tiny hand-checked rollouts.

Every comparison is exact (torch.equal): the storage copies and indexes tensors, and the numbers
checked are integers or quarter-integers, which float32 adds and halves without rounding.
"""

from __future__ import annotations

import pytest
import torch

from crl_bench.rl.storage import RolloutStorage, obs_spec_from_batch

T, N, H = 3, 2, 4
SPEC = {"rgb": ((2, 2, 3), torch.uint8), "objectgoal": ((1,), torch.int64)}


def _obs(v: int) -> dict[str, torch.Tensor]:
    """Observation whose every pixel of env i equals 10 * v + i (and goal = v)."""
    rgb = torch.stack([torch.full((2, 2, 3), 10 * v + i, dtype=torch.uint8) for i in range(N)])
    return {"rgb": rgb, "objectgoal": torch.full((N, 1), v, dtype=torch.int64)}


def _state(v: float) -> tuple[torch.Tensor, torch.Tensor]:
    return torch.full((1, N, H), v), torch.full((1, N, H), -v)


def _filled() -> RolloutStorage:
    """Three steps; env 0 truncated after step 1 (final value 7), env 1 terminated after step 0."""
    st = RolloutStorage(T, N, SPEC, hidden_size=H)
    st.reset(_obs(0))
    dones = [[False, True], [True, False], [False, False]]
    truncs = [[False, False], [True, False], [False, False]]
    for t in range(T):
        st.insert(
            next_obs=_obs(t + 1),
            next_state=_state(t + 1.0),
            actions=torch.tensor([t, t + 1]),
            log_probs=torch.tensor([-0.1 * t, -0.2]),
            values=torch.tensor([float(t), 0.5]),
            rewards=torch.tensor([1.0, 2.0 * t]),
            dones=torch.tensor(dones[t]),
            truncated=torch.tensor(truncs[t]),
            bootstrap_values=torch.tensor([7.0, float("nan")]),
        )
    return st


def test_insert_bookkeeping():
    st = _filled()
    assert st.step == T
    assert st.obs["rgb"].shape == (T, N, 2, 2, 3) and st.obs["rgb"].dtype == torch.uint8
    assert st.obs["rgb"][:, 1, 0, 0, 0].tolist() == [1, 11, 21]  # obs[t] is step t's input
    assert st.next_obs["rgb"][:, 0, 0, 0].tolist() == [30, 31]
    assert st.next_obs["objectgoal"].tolist() == [[3], [3]]
    assert st.actions.tolist() == [[0, 1], [1, 2], [2, 3]]
    assert st.prev_actions[1:].tolist() == [[0, 1], [1, 2]] and st.next_prev_actions.tolist() == [2, 3]
    assert st.episode_starts.tolist() == [[True, True], [False, True], [True, False]]
    assert st.next_episode_starts.tolist() == [False, False]
    assert st.dones.tolist() == [[False, True], [True, False], [False, False]]
    assert st.truncated.tolist() == [[False, False], [True, False], [False, False]]
    # Bootstrap values are kept only where truncated; NaN elsewhere never gets in.
    assert st.bootstrap_values.tolist() == [[0.0, 0.0], [7.0, 0.0], [0.0, 0.0]]
    assert st.rewards.tolist() == [[1.0, 0.0], [1.0, 2.0], [1.0, 4.0]]
    assert all((s == 0).all() for s in st.state0)
    assert torch.equal(st.next_state[0], _state(3.0)[0])
    obs, state, prev, starts = st.step_inputs()
    assert obs["rgb"][1, 0, 0, 0] == 31 and prev.tolist() == [2, 3] and starts.tolist() == [False, False]
    assert state[1][0, 0, 0] == -3.0
    with pytest.raises(RuntimeError, match="full"):
        st.insert(
            _obs(9),
            _state(9.0),
            torch.zeros(N),
            torch.zeros(N),
            torch.zeros(N),
            torch.zeros(N),
            torch.zeros(N, dtype=torch.bool),
        )


def test_truncated_implies_done_and_needs_bootstrap():
    st = RolloutStorage(2, N, SPEC, hidden_size=H)
    st.reset(_obs(0))
    z = torch.zeros(N)
    st.insert(_obs(1), _state(1.0), z, z, z, z, torch.tensor([False, False]), torch.tensor([True, False]), z)
    assert st.dones[0].tolist() == [True, False] and st.episode_starts[1].tolist() == [True, False]
    with pytest.raises(ValueError, match="bootstrap"):
        st.insert(_obs(2), _state(2.0), z, z, z, z, torch.tensor([True, False]), torch.tensor([True, False]))


def test_after_update_carries_last_step_forward():
    st = _filled()
    st.after_update()
    assert st.step == 0
    obs, state, prev, starts = st.step_inputs()
    assert obs["rgb"][:, 0, 0, 0].tolist() == [30, 31]
    assert prev.tolist() == [2, 3] and starts.tolist() == [False, False]
    assert torch.equal(st.state0[0], _state(3.0)[0])
    assert torch.equal(state[1], _state(3.0)[1])
    # The carried state is a copy: a new insert does not change state0.
    z = torch.zeros(N)
    st.insert(_obs(4), _state(4.0), z, z, z, z, torch.tensor([True, False]))
    assert torch.equal(st.state0[0], _state(3.0)[0])
    assert st.episode_starts[:2].tolist() == [[False, False], [True, False]]


def test_compute_gae_uses_ppo_math():
    st = _filled()
    adv, ret = st.compute_gae(torch.tensor([2.0, 1.0]), gamma=0.5, lam=1.0)
    # env 0: t2: 1 + 0.5*2 - 2 = 0; t1 (truncated): 1 + 0.5*7 - 1 = 3.5; t0: 1 + 0.5*1 - 0 + 0.5*3.5 = 3.25
    # env 1: t2: 4 + 0.5*1 - 0.5 = 4; t1: 2 + 0.5*0.5 - 0.5 + 0.5*4 = 3.75; t0 (terminated): 0 - 0.5
    # Exact: every number here is a multiple of 1/4 below 16, so float32 adds and halves it without rounding.
    assert torch.equal(adv, torch.tensor([[3.25, -0.5], [3.5, 3.75], [0.0, 4.0]]))
    assert torch.equal(ret, adv + st.values)


@pytest.mark.parametrize("num_mb", [1, 2, 3, 5])
def test_minibatches_cover_every_env_once_with_whole_sequences(num_mb):
    n, t = 5, 4
    st = RolloutStorage(t, n, {"x": ((), torch.float32)}, hidden_size=3)
    st.reset(
        {"x": torch.arange(n, dtype=torch.float32)},
        state=(torch.arange(n).float().view(1, n, 1).expand(1, n, 3), torch.zeros(1, n, 3)),
    )
    for s in range(t):
        z = torch.zeros(n)
        st.insert(
            {"x": torch.arange(n) + 100.0 * (s + 1)},
            (torch.zeros(1, n, 3), torch.zeros(1, n, 3)),
            torch.arange(n) + 10 * s,
            z,
            z,
            z,
            torch.zeros(n, dtype=torch.bool),
        )
    adv = torch.arange(t * n, dtype=torch.float32).view(t, n)
    ret = adv + 0.5
    seen = []
    mbs = list(st.recurrent_minibatches(adv, ret, num_mb, generator=torch.Generator().manual_seed(0)))
    assert len(mbs) == num_mb
    for mb in mbs:
        idx = mb["env_indices"]
        seen += idx.tolist()
        b = len(idx)
        assert n // num_mb <= b <= -(-n // num_mb)
        assert mb["obs"]["x"].shape == (t, b) and mb["actions"].shape == (t, b)
        assert mb["state0"][0].shape == (1, b, 3)
        # Whole sequences of the right envs, in time order (exact: indexing, and integer-valued floats).
        assert torch.equal(mb["obs"]["x"], idx.float() + 100.0 * torch.arange(t).view(t, 1))
        assert torch.equal(mb["actions"], idx + 10 * torch.arange(t).view(t, 1))
        assert torch.equal(mb["state0"][0][0, :, 0], idx.float())
        assert torch.equal(mb["advantages"], adv[:, idx])
        assert torch.equal(mb["returns"], ret[:, idx])
        for key in ("prev_actions", "episode_starts", "log_probs", "values"):
            assert mb[key].shape == (t, b)
    assert sorted(seen) == list(range(n))


def test_too_many_minibatches_and_incomplete_rollout_raise():
    st = _filled()
    adv = torch.zeros(T, N)
    with pytest.raises(ValueError, match="num_minibatches"):
        list(st.recurrent_minibatches(adv, adv, N + 1))
    with pytest.raises(ValueError, match="num_minibatches"):
        list(st.recurrent_minibatches(adv, adv, 0))
    st.after_update()
    with pytest.raises(RuntimeError, match="incomplete"):
        list(st.recurrent_minibatches(adv, adv, 1))


def test_missing_obs_key_and_spec_from_batch():
    obs = _obs(0)
    spec = obs_spec_from_batch(obs)
    assert spec == {"rgb": ((2, 2, 3), torch.uint8), "objectgoal": ((1,), torch.int64)}
    st = RolloutStorage(T, N, spec, hidden_size=H)
    with pytest.raises(ValueError, match="objectgoal"):
        st.reset({"rgb": obs["rgb"]})
