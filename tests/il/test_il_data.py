"""DAgger's schedule, inflection weights and the oracle/agent mixture of the data collector."""

import numpy as np
import pytest
import torch
from il_fake_corridor import FakeCorridor, PixelMeanEncoder

from crl_bench.il.data import (
    collect_episode,
    dagger_beta,
    episodes_from_state,
    episodes_to_state,
    inflection_weights,
    pad_batch,
)
from crl_bench.il.seq2seq import Seq2SeqPolicy


def test_dagger_beta_is_vlnce_schedule():
    # float64 powers of 0.75: exact or within an ulp of the literal
    assert [dagger_beta(i) for i in range(4)] == pytest.approx([1.0, 0.75, 0.5625, 0.421875])
    assert dagger_beta(9) == pytest.approx(0.75**9)
    assert dagger_beta(3, base=0.0) == 0.0
    with pytest.raises(ValueError):
        dagger_beta(-1)


def test_inflection_weights_on_hand_made_actions():
    labels = torch.tensor([1, 1, 2, 2, 2, 1, 0])
    expected = [3.2, 1.0, 3.2, 1.0, 1.0, 3.2, 3.2]  # the first step counts as an inflection (VLN-CE)
    # float32 3.2 against float64 3.2: one rounding (3e-8 relative), inside approx's default rel=1e-6
    assert inflection_weights(labels, 3.2).tolist() == pytest.approx(expected)
    assert inflection_weights(labels, 1.0).tolist() == [1.0] * 7


def _policy(always: int | None = None):
    torch.manual_seed(0)
    p = Seq2SeqPolicy(2, "instruction", vocab_size=8, hidden_size=16, visual_size=8, embed_size=4,
                      instruction_size=8, action_embed_size=4)
    if always is not None:  # an agent that always takes `always`
        with torch.no_grad():
            p.action_head.weight.zero_()
            p.action_head.bias.fill_(-10.0)
            p.action_head.bias[always] = 10.0
    return p


def test_teacher_forcing_executes_the_oracle():
    env = FakeCorridor([3])
    ep = collect_episode(env, 0, PixelMeanEncoder(), _policy(), 1.0, np.random.default_rng(0))
    assert ep.labels.tolist() == [1, 1, 1, 0]
    assert ep.prev_actions.tolist() == [6, 1, 1, 1]  # 6 = "none"
    assert ep.features.shape == (4, 2)
    assert ep.goal["instruction"].tolist() == [4, 0, 0] and ep.goal["instruction_length"].tolist() == [1]


def test_beta_zero_executes_the_agent_but_labels_with_the_oracle():
    env = FakeCorridor([2])
    ep = collect_episode(env, 0, PixelMeanEncoder(), _policy(always=2), 0.0, np.random.default_rng(0), max_steps=5)
    assert len(ep) == 5  # the agent only turns, so the episode runs to max_steps
    assert ep.labels.tolist() == [1] * 5  # the oracle still says forward at every step
    assert ep.prev_actions.tolist() == [6, 2, 2, 2, 2]


def test_beta_mixes_in_proportion():
    env = FakeCorridor([10_000])
    ep = collect_episode(env, 0, PixelMeanEncoder(), _policy(always=2), 0.75, np.random.default_rng(1),
                         max_steps=400)
    executed = ep.prev_actions[1:]
    assert 0.65 < float((executed == 1).float().mean()) < 0.85  # the oracle's forward ~ 75% of steps


def test_pad_batch_and_state_round_trip():
    env = FakeCorridor([1, 3])
    eps = [collect_episode(env, k, PixelMeanEncoder(), _policy(), 1.0, np.random.default_rng(0)) for k in (0, 1)]
    b = pad_batch(eps, 3.2)
    assert b["features"].shape == (4, 2, 2) and b["lengths"].tolist() == [2, 4]
    # float32 3.2 against float64 3.2 (one rounding); labels [1, 0], then padding
    assert b["weights"][:, 0].tolist() == pytest.approx([3.2, 3.2, 0, 0])
    back = episodes_from_state(episodes_to_state(eps))
    for a, c in zip(eps, back):
        assert torch.equal(a.features, c.features) and torch.equal(a.labels, c.labels)
        assert torch.equal(a.prev_actions, c.prev_actions) and torch.equal(a.goal["instruction"], c.goal["instruction"])


def test_raw_frames_episodes_keep_uint8_frames():
    """scratch's collector keeps each step's frame (uint8, channels first) instead of a feature."""
    from crl_bench.il.seq2seq import RawFrames

    env = FakeCorridor([1, 3])
    eps = [collect_episode(env, k, RawFrames(), _policy(), 1.0, np.random.default_rng(0)) for k in (0, 1)]
    assert eps[0].features.dtype == torch.uint8 and eps[0].features.shape == (2, 3, 4, 4)
    assert eps[1].features[:, 0, 0, 0].tolist() == [0, 20, 40, 60]  # the corridor's frame at each position
    b = pad_batch(eps, 3.2)
    assert b["features"].dtype == torch.uint8 and b["features"].shape == (4, 2, 3, 4, 4)
    back = episodes_from_state(episodes_to_state(eps))
    assert all(torch.equal(a.features, c.features) for a, c in zip(eps, back))
