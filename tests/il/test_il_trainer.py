"""The imitation trainer: DAgger aggregates over iterations, BC overfits a tiny set, resume is exact."""

import pytest
import torch
from il_fake_corridor import FakeCorridor, PixelMeanEncoder
from tolerance import accumulation_atol, assert_same_sum, layer_fan_ins, scale_of

from crl_bench.checkpoint import load_state
from crl_bench.il.config import ILConfig
from crl_bench.il.trainer import ILTrainer, build_policy, env_collector


def _cfg(**kw):
    base = dict(hidden_size=32, visual_size=16, embed_size=8, instruction_size=16, action_embed_size=8,
                batch_size=2, lr=3e-3, max_episode_steps=12)
    return ILConfig(**{**base, **kw})


def _trainer(cfg, run_dir, distances=(1, 2, 3, 4)):
    env = FakeCorridor(distances)
    policy = build_policy(cfg, PixelMeanEncoder.feature_dim, "instruction", vocab_size=8)
    return ILTrainer(cfg, policy, env_collector(env, PixelMeanEncoder(), list(range(len(distances))),
                                                cfg.max_episode_steps), run_dir)


def test_dagger_schedule_and_aggregation(tmp_path):
    seen = []

    def collect(policy, beta, rng):
        seen.append(beta)
        return _trainer(_cfg(), tmp_path / "x").collect(policy, beta, rng)[:2]

    cfg = _cfg(learner="dagger", iterations=3, epochs=1)
    tr = ILTrainer(cfg, build_policy(cfg, 2, "instruction", vocab_size=8), collect, tmp_path / "run")
    logs = tr.train()
    assert seen == pytest.approx([1.0, 0.75, 0.5625])
    assert [log["episodes"] for log in logs] == [2, 4, 6]  # each iteration trains on all data so far
    assert len(tr.episodes) == 6
    assert (tmp_path / "run" / "policy.safetensors").is_file()
    assert len((tmp_path / "run" / "metrics.csv").read_text().splitlines()) == 4


def test_bc_runs_one_iteration_of_teacher_forcing(tmp_path):
    tr = _trainer(_cfg(learner="bc", iterations=5, epochs=1), tmp_path)
    logs = tr.train()
    assert len(logs) == 1 and logs[0]["beta"] == 1.0
    for e in tr.episodes:  # teacher forcing: the executed actions are the labels
        assert torch.equal(e.prev_actions[1:], e.labels[:-1])


def test_bc_overfits_a_tiny_set(tmp_path):
    # the goal distance is only in the instruction: STOP at the right step needs the instruction
    tr = _trainer(_cfg(learner="bc", epochs=150), tmp_path)
    logs = tr.train()
    assert logs[-1]["loss"] < 0.25 * logs[0]["loss"]
    assert logs[-1]["accuracy"] == 1.0


def test_resume_after_a_stop_gives_the_same_weights(tmp_path):
    cfg = _cfg(learner="dagger", iterations=2, epochs=3)
    full = _trainer(cfg, tmp_path / "full")
    full.train()
    part = _trainer(cfg, tmp_path / "part")
    assert len(part.train(stop_after=4)) == 4  # stopped in iteration 1, after its first epoch
    resumed = _trainer(cfg, tmp_path / "part")  # a fresh process: new weights, empty data
    assert len(resumed.train(resume=True)) == 2
    assert len(resumed.episodes) == len(full.episodes) == 8
    a, b = full.policy.state_dict(), resumed.policy.state_dict()
    assert all(torch.equal(a[k], b[k]) for k in a)
    final, _ = load_state(tmp_path / "part" / "policy.safetensors")
    assert all(torch.equal(final["policy"][k], a[k]) for k in a)


def test_resume_refuses_another_config(tmp_path):
    _trainer(_cfg(epochs=1), tmp_path).train()
    with pytest.raises(ValueError, match="another config"):
        _trainer(_cfg(epochs=2), tmp_path).train(resume=True)


def test_config_validates():
    with pytest.raises(ValueError, match="learner"):
        ILConfig(learner="ppo")
    assert ILConfig(learner="bc", iterations=10).num_iterations == 1
    assert ILConfig(learner="dagger", iterations=10).num_iterations == 10


def test_episodes_per_iteration_draws_distinct_episodes():
    import numpy as np

    cfg = _cfg()
    policy = build_policy(cfg, PixelMeanEncoder.feature_dim, "instruction", vocab_size=8)
    collect = env_collector(FakeCorridor((1, 2, 3, 4, 5, 6)), PixelMeanEncoder(), list(range(6)), 12,
                            per_iteration=3)
    lengths = [[len(e) for e in collect(policy, 1.0, np.random.default_rng([0, i]))] for i in (0, 0, 1)]
    assert len(lengths[0]) == 3 and len(set(lengths[0])) == 3  # distinct episodes (lengths follow distances)
    assert lengths[0] == lengths[1] and lengths[0] == sorted(lengths[0])  # seeded, walked in index order
    assert lengths[2] != lengths[0]  # another iteration draws others


def test_epochs_default_to_vlnce_per_learner(tmp_path):
    """VLN-CE trains teacher forcing for 15 epochs (seq2seq.yaml) and each DAgger iteration for 4
    (seq2seq_da.yaml); ``epochs`` overrides both, and the trainer runs that many."""
    from crl_bench.profiles import get_il_profile

    assert ILConfig(learner="bc").num_epochs == 15 and ILConfig(learner="dagger").num_epochs == 4
    assert ILConfig(learner="bc", epochs=2).num_epochs == 2
    assert get_il_profile("small", "instructionnav", "bc").num_epochs == 15
    assert get_il_profile("small", "instructionnav", "dagger").num_epochs == 4
    logs = _trainer(_cfg(learner="bc", epochs=None), tmp_path).train()
    assert [r["epoch"] for r in logs] == list(range(15))
    with pytest.raises(ValueError, match="epochs"):
        ILConfig(epochs=0)


class _LoudEncoder(PixelMeanEncoder):
    """The same information as PixelMeanEncoder, on a 13x larger scale and shifted."""

    def forward(self, x):
        return super().forward(x) * 13.0 + 3.0


@pytest.mark.parametrize("normalize", [True, False])
def test_feature_standardisation_compares_encoders_by_content_not_scale(tmp_path, normalize):
    """With ``normalize_features`` an encoder's features scaled and shifted train the very same
    policy (the trainer standardises them with iteration 0's data); without it they do not."""
    cfg = _cfg(learner="bc", epochs=3, normalize_features=normalize)
    weights = []
    for name, enc in (("quiet", PixelMeanEncoder()), ("loud", _LoudEncoder())):
        policy = build_policy(cfg, PixelMeanEncoder.feature_dim, "instruction", vocab_size=8)
        env = FakeCorridor((1, 2, 3, 4))
        tr = ILTrainer(cfg, policy, env_collector(env, enc, [0, 1, 2, 3], cfg.max_episode_steps), tmp_path / name)
        tr.train()
        weights.append(tr.policy.visual_fc[0].weight.detach().clone())
        fitted = torch.cat([e.features for e in tr.episodes])
        std = tr.policy.feature_std
        assert torch.equal(std, torch.ones(2)) != normalize
        if normalize:  # the same statistic of the same features, maybe summed in another order
            assert_same_sum(std[0], fitted[:, 0].std(correction=0), [len(fitted), len(fitted)])
    # Standardised, the two encoders' features differ by rounding only. Each update's gradient then
    # differs by at most float32 summation order over the policy's layers (12 steps of the
    # recurrence) and the batch's steps, and Adam's step keeps relative errors, so the weights part
    # by at most that bound per update, adding over the updates (tests/tolerance.py). Without
    # standardisation they part by 2.6e-2 here (and by 6e-8 with it).
    updates = cfg.epochs * -(-4 // cfg.batch_size)
    fans = layer_fan_ins(tr.policy, steps=cfg.max_episode_steps) + [cfg.batch_size * cfg.max_episode_steps]
    atol = updates * accumulation_atol(fans, scale_of(*weights))
    assert torch.allclose(weights[0], weights[1], rtol=0, atol=atol) == normalize, (atol, weights[0] - weights[1])


def test_first_iteration_all_takes_the_whole_set_where_the_oracle_acts_alone():
    import numpy as np

    cfg = _cfg()
    policy = build_policy(cfg, PixelMeanEncoder.feature_dim, "instruction", vocab_size=8)
    corridor = FakeCorridor((1, 2, 3, 4, 5, 6))
    for first_all, sizes in ((True, [6, 3]), (False, [3, 3])):
        collect = env_collector(corridor, PixelMeanEncoder(), list(range(6)), 12, per_iteration=3, first_all=first_all)
        got = [len(collect(policy, beta, np.random.default_rng([0, i]))) for i, beta in enumerate((1.0, 0.75))]
        assert got == sizes
    small = __import__("crl_bench.profiles", fromlist=["get_il_profile"]).get_il_profile("small", "instructionnav",
                                                                                          "dagger")
    assert small.first_iteration_all and small.episodes_per_iteration == 100


def test_config_differences_read_missing_fields_as_defaults():
    import dataclasses

    cfg = ILConfig(learner="dagger", lr=1e-3)
    saved = dataclasses.asdict(cfg)
    assert cfg.differences(saved) == []
    del saved["first_iteration_all"]  # a record from before the field existed
    assert cfg.differences(saved) == [] and cfg.replace(first_iteration_all=True).differences(saved) == [
        "first_iteration_all"]
    assert cfg.differences({**saved, "lr": 2e-3, "seed": 4}) == ["seed", "lr"]
