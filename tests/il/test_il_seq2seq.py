"""The Seq2Seq policy: stepping it equals running it over the sequence; every goal branch works."""

import pytest
import torch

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
        valid = lengths > k
        assert torch.allclose(logits[valid], seq[k][valid], atol=1e-5)


def test_instruction_padding_is_ignored():
    torch.manual_seed(0)
    p = Seq2SeqPolicy(5, "instruction", vocab_size=11, hidden_size=16)
    ids = torch.tensor([[3, 4, 5, 0, 0]])
    other = torch.tensor([[3, 4, 5, 9, 9]])  # same first 3 tokens, junk past the length
    n = torch.tensor([[3]])
    assert torch.allclose(p.embed_goal({"instruction": ids, "instruction_length": n}),
                          p.embed_goal({"instruction": other, "instruction_length": n}))
    assert not torch.allclose(p.embed_goal({"instruction": ids, "instruction_length": n}),
                              p.embed_goal({"instruction": other, "instruction_length": torch.tensor([[5]])}))


def test_bad_arguments_are_named():
    with pytest.raises(ValueError, match="unknown goal"):
        Seq2SeqPolicy(5, "pointgoal")
    with pytest.raises(ValueError, match="vocab_size"):
        Seq2SeqPolicy(5, "instruction")
    with pytest.raises(ValueError, match="rnn_type"):
        Seq2SeqPolicy(5, None, rnn_type="transformer")
