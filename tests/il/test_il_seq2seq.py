"""The Seq2Seq policy: stepping it equals running it over the sequence; every goal branch works."""

import pytest
import torch
from tolerance import accumulation_atol, assert_differs, assert_same_sum, elementwise_atol, layer_fan_ins

from crl_bench.il.seq2seq import Seq2SeqPolicy


@pytest.mark.parametrize("rnn_type", ["gru", "lstm"])
@pytest.mark.parametrize("goal", ["instruction", "objectgoal", "imagegoal", None])
def test_step_equals_sequence(goal, rnn_type):
    torch.manual_seed(0)
    p = Seq2SeqPolicy(5, goal, vocab_size=11, hidden_size=16, rnn_type=rnn_type, visual_size=8)
    t, b = 6, 3
    feats = torch.randn(t, b, 5)
    prev = torch.randint(0, 6, (t, b))
    prev[0] = p.none_action
    lengths = torch.tensor([6, 2, 4])
    goal_in = {"instruction": torch.randint(1, 11, (b, 7)), "instruction_length": torch.tensor([[7], [3], [1]]),
               "objectgoal": torch.tensor([[0], [5], [16]]), "imagegoal": torch.randn(b, 5)}
    seq = p(feats, goal_in, prev, lengths)
    assert seq.shape == (t, b, 6)
    g = p.embed_goal(goal_in)
    state = p.initial_state(b)
    for k in range(t):
        logits, state = p.step(feats[k], g, prev[k], state)
        valid = lengths > k  # one step at a time against the packed sequence (tests/tolerance.py)
        assert_same_sum(logits[valid], seq[k][valid], layer_fan_ins(p, steps=t))


def test_instruction_padding_is_ignored():
    torch.manual_seed(0)
    p = Seq2SeqPolicy(5, "instruction", vocab_size=11, hidden_size=16)
    ids = torch.tensor([[3, 4, 5, 0, 0]])
    other = torch.tensor([[3, 4, 5, 9, 9]])  # same first 3 tokens, junk past the length
    n = torch.tensor([[3]])
    fans = layer_fan_ins(p, steps=5)
    assert_same_sum(p.embed_goal({"instruction": ids, "instruction_length": n}),
                    p.embed_goal({"instruction": other, "instruction_length": n}), fans)
    assert_differs(p.embed_goal({"instruction": ids, "instruction_length": n}),
                   p.embed_goal({"instruction": other, "instruction_length": torch.tensor([[5]])}), fans)


def test_bad_arguments_are_named():
    with pytest.raises(ValueError, match="unknown goal"):
        Seq2SeqPolicy(5, "pointgoal")
    with pytest.raises(ValueError, match="vocab_size"):
        Seq2SeqPolicy(5, "instruction")
    with pytest.raises(ValueError, match="rnn_type"):
        Seq2SeqPolicy(5, None, rnn_type="transformer")


def test_pixel_encoder_is_trained_end_to_end_and_skips_padding():
    """scratch: the policy encodes uint8 frames itself; stepping equals the sequence, padding frames
    are never encoded, the imitation loss reaches the encoder, RawFrames inverts to_image exactly."""
    from crl_bench.il.seq2seq import RawFrames
    from crl_bench.models.encoders import make_encoder
    from crl_bench.models.policy import to_image

    torch.manual_seed(0)
    frames = torch.randint(0, 256, (4, 16, 16, 3), dtype=torch.uint8)
    assert torch.equal(RawFrames()(to_image(frames)), frames.permute(0, 3, 1, 2))
    enc = make_encoder("small_cnn", 36)
    p = Seq2SeqPolicy(enc.feature_dim, "imagegoal", hidden_size=16, visual_size=8, pixel_encoder=enc)
    t, b = 5, 3
    feats = torch.randint(0, 256, (t, b, 3, 36, 36), dtype=torch.uint8)
    prev = torch.randint(0, 6, (t, b))
    prev[0] = p.none_action
    lengths = torch.tensor([5, 2, 4])
    goal_in = {"imagegoal": torch.randint(0, 256, (b, 3, 36, 36), dtype=torch.uint8)}
    seen = []
    hook = enc.register_forward_hook(lambda m, i, o: seen.append(i[0].shape[0]))
    seq = p(feats, goal_in, prev, lengths)
    hook.remove()
    assert seen == [b, int(lengths.sum())]  # the goal images, then only the real steps' frames
    junk = feats.clone()
    junk[2:, 1] = 7  # episode 1 has 2 steps: frames past them must not matter
    fans = layer_fan_ins(p, steps=t)
    assert_same_sum(p(junk, goal_in, prev, lengths)[:, 1][:2], seq[:, 1][:2], fans)
    g = p.embed_goal(goal_in)
    state = p.initial_state(b)
    for k in range(t):
        logits, state = p.step(feats[k], g, prev[k], state)
        assert_same_sum(logits[lengths > k], seq[k][lengths > k], fans)
    seq.sum().backward()
    assert enc.fc.weight.grad is not None and enc.fc.weight.grad.abs().sum() > 0
    assert any(n.startswith("pixel_encoder.") for n in p.state_dict())


def test_feature_stats_standardise_frozen_features():
    policy = Seq2SeqPolicy(3, None, hidden_size=8, visual_size=4)
    feats = torch.randn(50, 3) * torch.tensor([0.01, 5.0, 0.0]) + torch.tensor([2.0, -1.0, 7.0])
    assert torch.equal(policy.visual(feats), feats)  # the identity until the statistics are set
    policy.set_feature_stats(feats)
    out = policy.visual(feats)
    # (f - mean) / std in float32: each value is off by the rounding of f - mean (at the scale of
    # max |f|) over the smallest std (0.01 here); the mean and std of 50 of them add 50 terms
    # (tests/tolerance.py)
    each = elementwise_atol(3, float(feats[:, :2].abs().max())) / float(feats[:, :2].std(0, correction=0).min())
    assert torch.allclose(out[:, :2].mean(0), torch.zeros(2), rtol=0, atol=each + accumulation_atol([50], 3.0))
    assert torch.allclose(out[:, :2].std(0, correction=0), torch.ones(2), rtol=0,
                          atol=2 * each + accumulation_atol([50, 50], 9.0))
    assert torch.isfinite(out).all() and torch.equal(out[:, 2], torch.zeros(50))  # a dead unit stays 0
    state = policy.state_dict()
    assert torch.equal(state["feature_std"][:2], feats[:, :2].std(0, correction=0))
    fresh = Seq2SeqPolicy(3, None, hidden_size=8, visual_size=4)
    fresh.load_state_dict(state)
    assert torch.equal(fresh.visual(feats), out)
