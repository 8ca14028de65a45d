"""End to end on the real CRL-InstructionNav-v0: collect oracle episodes with a frozen encoder loaded
from the common format, train BC a little, and score the agent with the VLN-CE metrics."""

import gymnasium as gym
import pytest

from crl_bench.checkpoint import load_encoder, save_encoder
from crl_bench.harness.evaluate import evaluate, make_eval_env, summarize
from crl_bench.il.agent import Seq2SeqAgent
from crl_bench.il.config import ILConfig
from crl_bench.il.trainer import ILTrainer, build_policy, env_collector
from crl_bench.models.encoders import make_encoder
from crl_bench.tasks.instructionnav import load_vocabulary


def test_bc_on_instructionnav_end_to_end(tmp_path):
    import crl_bench.tasks  # noqa: F401  (registers the tasks)

    save_encoder(tmp_path / "enc", make_encoder("small_cnn", 48), {"method": "random"})
    encoder, manifest = load_encoder(tmp_path / "enc")
    cfg = ILConfig(learner="bc", epochs=2, batch_size=2, image_size=48, hidden_size=64)
    env = gym.make("CRL-InstructionNav-v0", split="train", num_envs=1, episodes="fixed", image_size=48)
    try:
        policy = build_policy(cfg, manifest["feature_dim"], "instruction", vocab_size=len(load_vocabulary()))
        trainer = ILTrainer(cfg, policy, env_collector(env, encoder, [0, 1], cfg.max_episode_steps), tmp_path / "run")
        logs = trainer.train()
    finally:
        env.close()
    assert len(logs) == 2
    for e in trainer.episodes:
        assert e.labels[-1] == 0 and 5 < len(e) < 500  # the oracle walked to the goal and STOPped
        assert e.features.shape == (len(e), encoder.feature_dim)
        assert int(e.goal["instruction_length"]) > 3
    env = make_eval_env("instructionnav", "val_unseen", image_size=48, max_episode_steps=10)
    try:
        records = evaluate(env, Seq2SeqAgent(policy, encoder), [0], progress=False)
    finally:
        env.close()
    summary = summarize(records)
    for m in ("success", "spl", "ndtw", "sdtw", "oracle_success", "distance_to_goal"):
        assert m in summary
    assert 0.0 <= summary["ndtw"] <= 1.0 and summary["distance_to_goal"] > 0
    assert records[0].steps <= 10
    # one episode: SDTW is success x nDTW by definition (a float32 product, within approx's default)
    assert summary["sdtw"] == pytest.approx(summary["success"] * summary["ndtw"])
