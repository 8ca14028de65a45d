"""Tests for crl_bench.models.policy.ActorCritic (small CNN, tiny hidden sizes)."""

from __future__ import annotations

import pytest
import torch
from tolerance import assert_differs, assert_same_sum, layer_fan_ins

from crl_bench.models.encoders import make_encoder
from crl_bench.models.policy import FEATURES_KEY, GOAL_KEYS, ActorCritic, run_rnn_over_episodes

SIZE = 36
HIDDEN = 16
GOALS = [None, *GOAL_KEYS]


def _policy(goal, freeze=False, seed=0) -> ActorCritic:
    torch.manual_seed(seed)
    return ActorCritic(make_encoder("small_cnn", SIZE), goal, hidden_size=HIDDEN, freeze_encoder=freeze, visual_size=24)


def _obs(goal, n, seed=1, lead=()) -> dict[str, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    shape = (*lead, n)
    obs = {"rgb": torch.randint(0, 256, (*shape, SIZE, SIZE, 3), generator=g, dtype=torch.uint8)}
    if goal == "pointgoal_with_gps_compass":
        obs[goal] = torch.rand((*shape, 2), generator=g) * torch.tensor([5.0, 6.28]) - torch.tensor([0.0, 3.14])
    elif goal == "objectgoal":
        obs[goal] = torch.randint(0, 17, (*shape, 1), generator=g)
    elif goal == "imagegoal":
        obs[goal] = torch.randint(0, 256, (*shape, SIZE, SIZE, 3), generator=g, dtype=torch.uint8)
    elif goal == "gps_compass":
        obs[goal] = torch.rand((*shape, 3), generator=g) * 6.28 - 3.14
    return obs


@pytest.mark.parametrize("goal", GOALS)
def test_act_and_evaluate_shapes(goal):
    pol = _policy(goal)
    n = 3
    state = pol.initial_state(n)
    assert all(s.shape == (1, n, HIDDEN) for s in state)
    prev = torch.tensor([0, 5, 6])
    starts = torch.tensor([True, False, False])
    a, lp, v, (h, c) = pol.act(_obs(goal, n), state, prev, starts)
    assert a.shape == (n,) and a.dtype == torch.int64 and ((a >= 0) & (a < 6)).all()
    assert lp.shape == (n,) and v.shape == (n,) and (lp <= 0).all()
    assert h.shape == (1, n, HIDDEN) and c.shape == (1, n, HIDDEN)
    assert pol.get_value(_obs(goal, n), state, prev, starts).shape == (n,)

    t = 4
    seq = _obs(goal, n, lead=(t,))
    lp, ent, v = pol.evaluate_actions(
        seq,
        state,
        torch.zeros(t, n, dtype=torch.long),
        torch.zeros(t, n, dtype=torch.bool),
        torch.randint(0, 6, (t, n)),
    )
    assert lp.shape == ent.shape == v.shape == (t, n)
    assert torch.isfinite(lp).all() and (ent > 0).all()


@pytest.mark.parametrize("goal", ["pointgoal_with_gps_compass", "objectgoal"])
def test_goal_changes_output(goal):
    pol = _policy(goal)
    obs = _obs(goal, 2)
    other = dict(obs, **{goal: _obs(goal, 2, seed=7)[goal]})
    state, prev, starts = pol.initial_state(2), torch.zeros(2, dtype=torch.long), torch.ones(2, dtype=torch.bool)
    v1 = pol.get_value(obs, state, prev, starts)
    v2 = pol.get_value(other, state, prev, starts)
    assert_differs(v1, v2, layer_fan_ins(pol), goal)


def test_episode_starts_resets_state_and_previous_action():
    pol = _policy(None)
    n = 2
    obs = _obs(None, n)
    yes, no = torch.ones(n, dtype=torch.bool), torch.zeros(n, dtype=torch.bool)

    def step(state, prev, starts):
        with torch.no_grad():
            dist, v, _ = pol(obs, state, prev, starts)
        return dist.logits, v

    # Reference: from a fresh state with the "none" previous action.
    logits_ref, v_ref = step(pol.initial_state(n), torch.zeros(n, dtype=torch.long), yes)
    # Build a non-trivial state by stepping a few times.
    state = pol.initial_state(n)
    for i in range(3):
        _, _, _, state = pol.act(_obs(None, n, seed=10 + i), state, torch.full((n,), 2), no)
    assert state[0].abs().sum() > 0
    stale_prev = torch.full((n,), 3)
    # With a reset, the stale state and previous action are ignored.
    # Same shapes and (masked) inputs on both sides, so equal bits on the CPUs we know; the
    # comparisons allow float32 summation order all the same (tests/tolerance.py).
    fans = layer_fan_ins(pol)
    logits_r, v_r = step(state, stale_prev, yes)
    assert_same_sum(v_r, v_ref, fans)
    assert_same_sum(logits_r, logits_ref, fans)
    # Without a reset, the output differs.
    logits_nr, v_nr = step(state, stale_prev, no)
    assert_differs(v_nr, v_ref, fans)
    # The reset is per env: only env 0 resets.
    _, v_mix = step(state, stale_prev, torch.tensor([True, False]))
    assert_same_sum(v_mix[0], v_ref[0], fans)
    assert_same_sum(v_mix[1], v_nr[1], fans)
    # The previous action matters when there is no reset.
    _, v_other_prev = step(state, torch.full((n,), 1), no)
    assert_differs(v_other_prev, v_nr, fans)


@pytest.mark.parametrize("goal", [None, "imagegoal", "objectgoal"])
def test_evaluate_actions_matches_stepwise_act(goal):
    pol = _policy(goal)
    t, n = 7, 3
    seq = _obs(goal, n, lead=(t,))
    starts = torch.zeros(t, n, dtype=torch.bool)
    starts[0, 0] = True
    starts[2, 1] = True
    starts[4, 0] = starts[4, 2] = True
    starts[5, 1] = True
    g = torch.Generator().manual_seed(3)
    actions = torch.randint(0, 6, (t, n), generator=g)
    prev = torch.cat([torch.randint(0, 6, (1, n), generator=g), actions[:-1]])
    state0 = tuple(torch.randn(1, n, HIDDEN, generator=g) for _ in range(2))

    state = state0
    lps, vals = [], []
    with torch.no_grad():
        for i in range(t):
            dist, v, state = pol({k: x[i] for k, x in seq.items()}, state, prev[i], starts[i])
            lps.append(dist.log_prob(actions[i]))
            vals.append(v)
        lp, ent, v = pol.evaluate_actions(seq, state0, prev, starts, actions)
    # One LSTM call over the whole sequence against one per step: other summation chunks, errors
    # carried through t steps of the recurrence.
    fans = layer_fan_ins(pol, steps=t)
    assert_same_sum(lp, torch.stack(lps), fans)
    assert_same_sum(v, torch.stack(vals), fans)


def _stepwise_rnn(rnn, x, state0, starts):
    """Reference: one rnn call per step, state zeroed before each start."""
    h, c = state0
    outs = []
    for t in range(x.shape[0]):
        keep = (~starts[t]).float().view(1, -1, 1)
        out, (h, c) = rnn(x[t:t + 1], (h * keep, c * keep))
        outs.append(out)
    return torch.cat(outs)


@pytest.mark.parametrize("pattern", ["none", "first_only", "every_step", "random", "one_env"])
def test_packed_rnn_matches_stepwise_outputs_and_gradients(pattern):
    t, n, d = 9, 1 if pattern == "one_env" else 4, 5
    g = torch.Generator().manual_seed(7)
    starts = torch.zeros(t, n, dtype=torch.bool)
    if pattern == "first_only":
        starts[0] = True
    elif pattern == "every_step":
        starts[:] = True
    elif pattern in ("random", "one_env"):
        starts = torch.rand(t, n, generator=g) < 0.4
        starts[3, 0] = True
    torch.manual_seed(0)
    rnn = torch.nn.LSTM(d, 6)
    x = torch.randn(t, n, d, generator=g, requires_grad=True)
    state0 = tuple(torch.randn(1, n, 6, generator=g) for _ in range(2))
    w = torch.randn(t, n, 6, generator=g)  # a loss that weighs every output differently

    grads = []
    for run in (run_rnn_over_episodes, _stepwise_rnn):
        rnn.zero_grad()
        x.grad = None
        out = run(rnn, x, state0, starts)
        (out * w).sum().backward()
        grads.append((out.detach(), x.grad.clone(), [p.grad.clone() for p in rnn.parameters()]))
    (out_a, gx_a, gp_a), (out_b, gx_b, gp_b) = grads
    # t steps of the recurrence forward and back; a weight's gradient also sums over the t x n outputs.
    fans = layer_fan_ins(rnn, steps=t) + [t * n]
    assert_same_sum(out_a, out_b, fans)
    assert_same_sum(gx_a, gx_b, fans)
    for a, b in zip(gp_a, gp_b):
        assert_same_sum(a, b, fans)


def test_act_log_probs_match_evaluate():
    pol = _policy(None)
    n = 4
    obs, state = _obs(None, n), pol.initial_state(n)
    prev, starts = torch.zeros(n, dtype=torch.long), torch.ones(n, dtype=torch.bool)
    a, lp, v, _ = pol.act(obs, state, prev, starts)
    lp2, _, v2 = pol.evaluate_actions({k: x[None] for k, x in obs.items()}, state, prev[None], starts[None], a[None])
    fans = layer_fan_ins(pol)  # one step through the sequence path against the step path
    assert_same_sum(lp2[0], lp, fans)
    assert_same_sum(v2[0], v, fans)


def _loss(pol, goal):
    t, n = 3, 2
    lp, ent, v = pol.evaluate_actions(
        _obs(goal, n, lead=(t,)),
        pol.initial_state(n),
        torch.zeros(t, n, dtype=torch.long),
        torch.ones(t, n, dtype=torch.bool),
        torch.ones(t, n, dtype=torch.long),
    )
    return -(lp.sum() + v.sum() + ent.sum())


@pytest.mark.parametrize("goal", [None, "imagegoal"])
def test_frozen_encoder_gets_no_gradient_and_stays_eval(goal):
    pol = _policy(goal, freeze=True)
    assert all(not p.requires_grad for p in pol.encoder.parameters())
    pol.train()
    assert pol.training and pol.rnn.training and not pol.encoder.training
    _loss(pol, goal).backward()
    assert all(p.grad is None for p in pol.encoder.parameters())
    assert pol.visual_fc[0].weight.grad is not None and pol.visual_fc[0].weight.grad.abs().sum() > 0
    assert pol.actor.weight.grad.abs().sum() > 0
    pol.eval()
    assert not pol.encoder.training


def test_unfrozen_encoder_gets_gradient():
    pol = _policy(None, freeze=False)
    pol.train()
    assert pol.encoder.training
    _loss(pol, None).backward()
    grads = [p.grad for p in pol.encoder.parameters()]
    assert all(g is not None for g in grads) and sum(g.abs().sum() for g in grads) > 0


def test_precomputed_features_fast_path():
    pol = _policy("imagegoal", freeze=True)
    n = 3
    obs = _obs("imagegoal", n)
    state, prev, starts = pol.initial_state(n), torch.zeros(n, dtype=torch.long), torch.ones(n, dtype=torch.bool)
    feats = pol.features(obs)
    assert feats[FEATURES_KEY].shape == (n, pol.encoder.feature_dim)
    v_img = pol.get_value(obs, state, prev, starts)
    v_feat = pol.get_value(feats, state, prev, starts)  # no rgb / imagegoal at all
    assert_same_sum(v_feat, v_img, layer_fan_ins(pol))  # the same encoder pass on the same batch, then the same layers


@pytest.mark.parametrize("goal", GOAL_KEYS)
def test_missing_goal_key_raises_naming_it(goal):
    pol = _policy(goal)
    obs = _obs(goal, 2)
    del obs[goal]
    with pytest.raises(ValueError, match=goal):
        pol.act(obs, pol.initial_state(2), torch.zeros(2, dtype=torch.long), torch.ones(2, dtype=torch.bool))


def test_missing_rgb_and_bad_goal_name_raise():
    pol = _policy(None)
    with pytest.raises(ValueError, match="rgb"):
        pol.act({}, pol.initial_state(1), torch.zeros(1, dtype=torch.long), torch.ones(1, dtype=torch.bool))
    with pytest.raises(ValueError, match="unknown goal"):
        ActorCritic(make_encoder("small_cnn", SIZE), "pointgoal")


def test_deterministic_takes_argmax():
    pol = _policy(None)
    with torch.no_grad():
        pol.actor.weight.normal_(0, 1.0)
        pol.actor.bias.copy_(torch.tensor([0.0, 0.0, 0.0, 0.0, 3.0, 0.0]))
    n = 5
    obs, state = _obs(None, n), pol.initial_state(n)
    prev, starts = torch.zeros(n, dtype=torch.long), torch.ones(n, dtype=torch.bool)
    dist, _, _ = pol(obs, state, prev, starts)
    for _ in range(3):
        a, lp, _, _ = pol.act(obs, state, prev, starts, deterministic=True)
        assert torch.equal(a, dist.logits.argmax(-1))
        assert_same_sum(lp, dist.log_prob(a).detach(), layer_fan_ins(pol))


def test_objectgoal_out_of_range_raises():
    pol = _policy("objectgoal")
    obs = _obs("objectgoal", 2)
    obs["objectgoal"] = torch.tensor([[0], [17]])
    with pytest.raises(ValueError, match="objectgoal"):
        pol.act(obs, pol.initial_state(2), torch.zeros(2, dtype=torch.long), torch.ones(2, dtype=torch.bool))


def test_stop_logit_init_sets_the_untrained_stop_probability():
    obs = _obs(None, 8)
    for bias, lo, hi in ((0.0, 0.15, 0.19), (-3.0, 0.005, 0.015)):  # 1/6 = 0.167; e^-3 / (5 + e^-3) = 0.0099
        torch.manual_seed(0)
        policy = ActorCritic(make_encoder("small_cnn", SIZE), None, hidden_size=HIDDEN, visual_size=24,
                             stop_logit_init=bias)
        dist, _, _ = policy(obs, policy.initial_state(8), torch.full((8,), policy.none_action),
                                         torch.ones(8, dtype=torch.bool))
        p_stop = dist.probs[:, 0]
        assert ((p_stop > lo) & (p_stop < hi)).all(), (bias, p_stop)


@pytest.mark.parametrize("goal", [None, "imagegoal"])
def test_spatial_visual_input_reads_the_frozen_map_through_a_trained_layer(goal):
    torch.manual_seed(0)
    enc = make_encoder("small_cnn", SIZE)
    pol = ActorCritic(enc, goal, hidden_size=HIDDEN, freeze_encoder=True, visual_size=24, visual_input="spatial")
    assert pol.visual_fc[0].in_features == enc.spatial_dim() != enc.feature_dim
    obs = _obs(goal, 3)
    assert pol.features(obs)[FEATURES_KEY].shape == (3, enc.spatial_dim())
    pol.train()
    _loss(pol, goal).backward()
    assert all(p.grad is None for p in pol.encoder.parameters())
    assert pol.visual_fc[0].weight.grad.abs().sum() > 0
    pooled = _policy(goal, freeze=True)
    state, prev, starts = pol.initial_state(3), torch.zeros(3, dtype=torch.long), torch.ones(3, dtype=torch.bool)
    assert_differs(pol.get_value(obs, state, prev, starts), pooled.get_value(obs, state, prev, starts),
                   layer_fan_ins(pol))
    with pytest.raises(ValueError, match="visual_input"):
        ActorCritic(enc, goal, hidden_size=HIDDEN, visual_input="map")
