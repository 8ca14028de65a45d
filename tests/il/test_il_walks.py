"""The cache of the oracle's walks (crl_bench.il.walks): cached frames encode to the features the live
collector computes with beta = 1, a foreign or damaged cache is a named error, a killed build is
never read half-written and resumes, two builders of one cache render each walk once."""

import json
import os
import threading
import time

import numpy as np
import pytest
import torch
from il_fake_corridor import FakeCorridor, PixelMeanEncoder
from tolerance import assert_same_sum, layer_fan_ins

from crl_bench.harness.evaluate import make_eval_env
from crl_bench.il import walks as W
from crl_bench.il.trainer import build_policy, cached_collector, env_collector
from crl_bench.il.walks import Walk, WalkCache, WalkCacheError, encode_walks
from crl_bench.models.encoders import make_encoder
from crl_bench.profiles import get_il_profile
from crl_bench.registry import task_class


def _assert_same(live, cached, encoder):
    """The same frames encoded one step at a time (live) and in batches (cached): the encoder's
    features agree up to float32 summation order (tests/tolerance.py); labels and token ids exactly."""
    fans = layer_fan_ins(encoder)
    assert len(live) == len(cached)
    for a, b in zip(live, cached):
        assert torch.equal(a.labels, b.labels) and torch.equal(a.prev_actions, b.prev_actions)
        assert_same_sum(b.features, a.features, fans)
        assert sorted(a.goal) == sorted(b.goal)
        for k in a.goal:
            if a.goal[k].is_floating_point():
                assert_same_sum(b.goal[k], a.goal[k], fans)
            else:
                assert torch.equal(b.goal[k], a.goal[k])


@pytest.mark.parametrize("task", ["instructionnav", "imagenav"])
def test_cached_walks_encode_to_the_live_features(task, tmp_path):
    cfg = get_il_profile("smoke", task, episodes_per_iteration=2, seed=1)
    torch.manual_seed(0)
    encoder = make_encoder("small_cnn", cfg.image_size).eval()
    goal = task_class(task).GOAL_KEY
    policy = build_policy(cfg, encoder.feature_dim, goal, vocab_size=300)

    def make():
        return make_eval_env(task, "train", image_size=cfg.image_size, max_episode_steps=cfg.max_episode_steps)

    indices = list(range(40))
    env = make()
    try:  # the live collector walks at the cell's seed; the cache was walked at seed 0
        live = env_collector(env, encoder, indices, cfg.max_episode_steps, seed=cfg.seed, per_iteration=2)
        live_eps = live(policy, 1.0, np.random.default_rng([cfg.seed, 0]))
    finally:
        env.close()
    cache = WalkCache(tmp_path, task, "train", cfg.image_size, cfg.max_episode_steps, make, goal)
    collect = cached_collector(cache, encoder, indices, 2, live=None, batch_frames=7)
    try:
        cached_eps = collect(policy, 1.0, np.random.default_rng([cfg.seed, 0]))
    finally:
        cache.close()
    _assert_same(live_eps, cached_eps, encoder)
    assert len(list(cache.dir.glob("ep*.safetensors"))) == 2 and (cache.dir / "key.json").is_file()
    walk = cache.read(int(next(cache.dir.glob("ep*.safetensors")).stem[2:]))
    assert walk.frames.dtype == np.uint8 and walk.frames.shape[1:] == (cfg.image_size, cfg.image_size, 3)
    assert walk.prev_actions[0] == W.NO_ACTION and (walk.prev_actions[1:] == walk.labels[:-1]).all()


def _fake_cache(tmp_path, env=None):
    return WalkCache(tmp_path, "instructionnav", "train", 4, 10, lambda: env or FakeCorridor([1, 2, 3]), "instruction")


def test_beta_below_one_collects_live(tmp_path):
    calls = []
    collect = cached_collector(_fake_cache(tmp_path), PixelMeanEncoder(), [0, 1, 2], None,
                               live=lambda p, beta, rng: calls.append(beta) or [])
    assert collect(None, 0.75, np.random.default_rng(0)) == [] and calls == [0.75]
    assert not list(tmp_path.rglob("*.safetensors"))


def test_a_foreign_or_damaged_cache_is_a_named_error(tmp_path):
    cache = _fake_cache(tmp_path)
    assert cache.ensure([0, 1]) == 2
    key = json.loads((cache.dir / "key.json").read_text())
    (cache.dir / "key.json").write_text(json.dumps({**key, "render_code": "0" * 64}))
    with pytest.raises(WalkCacheError, match=r"key\.json is the key of another walk cache.*render_code.*delete"):
        _fake_cache(tmp_path).read(0)
    (cache.dir / "key.json").write_text(json.dumps(key))
    cache.path(0).write_bytes(cache.path(1).read_bytes())  # a walk of another episode
    with pytest.raises(WalkCacheError, match=r"ep00000\.safetensors is a walk of another cache or episode"):
        _fake_cache(tmp_path).read(0)
    blob = bytearray(cache.path(1).read_bytes())
    blob[-1] ^= 0xFF  # one flipped bit of the data
    cache.path(1).write_bytes(bytes(blob))
    with pytest.raises(WalkCacheError, match=r"ep00001\.safetensors is damaged.*checksum.*delete"):
        _fake_cache(tmp_path).read(1)
    cache.path(1).write_bytes(bytes(blob[:40]))  # truncated
    with pytest.raises(WalkCacheError, match=r"ep00001\.safetensors is damaged"):
        _fake_cache(tmp_path).read(1)
    with pytest.raises(WalkCacheError, match="never rendered"):
        _fake_cache(tmp_path).read(2)


class _KilledCorridor(FakeCorridor):
    """Dies (as a kill would) in the middle of its ``die_at``-th walk."""

    def __init__(self, distances, die_at):
        super().__init__(distances)
        self.walks, self.die_at = 0, die_at

    def reset(self, seed=None, options=None):
        self.walks += 1
        return super().reset(seed, options)

    def step(self, action):
        if self.walks == self.die_at:
            raise KeyboardInterrupt
        return super().step(action)


def test_a_killed_build_is_not_read_and_resumes(tmp_path):
    cache = _fake_cache(tmp_path, _KilledCorridor([1, 2, 3], die_at=3))
    with pytest.raises(KeyboardInterrupt):
        cache.ensure([0, 1, 2])
    stale = cache.dir / f".{cache.path(2).name}.abc123.tmp"  # what a kill inside the atomic write leaves
    stale.write_bytes(b"half a walk")
    os.utime(stale, (time.time() - 2 * W.STALE_TEMP_S,) * 2)
    fresh = cache.dir / f".{cache.path(2).name}.def456.tmp"  # another sweep's write in progress
    fresh.write_bytes(b"a walk being written")
    assert cache.missing([0, 1, 2]) == [2]
    before = W.RENDERED["episodes"]
    resumed = _fake_cache(tmp_path)
    assert resumed.ensure([0, 1, 2]) == 1 and W.RENDERED["episodes"] == before + 1
    assert not stale.exists() and fresh.exists()
    episodes = encode_walks([resumed.read(i) for i in range(3)], PixelMeanEncoder(), none_action=6)
    assert [e.labels.tolist() for e in episodes] == [[1, 0], [1, 1, 0], [1, 1, 1, 0]]
    assert episodes[2].prev_actions.tolist() == [6, 1, 1, 1]


class _SlowCorridor(FakeCorridor):
    def step(self, action):
        time.sleep(0.02)
        return super().step(action)


def test_two_builders_of_one_cache_render_each_walk_once(tmp_path):
    before, counts = W.RENDERED["episodes"], []
    builders = [threading.Thread(target=lambda: counts.append(_fake_cache(tmp_path, _SlowCorridor([3, 3, 3]))
                                                            .ensure([0, 1, 2]))) for _ in range(2)]
    for b in builders:
        b.start()
        time.sleep(0.05)  # the first holds the lock, rendering, when the second arrives
    for b in builders:
        b.join(60)
    assert sorted(counts) == [0, 3] and W.RENDERED["episodes"] == before + 3
    assert _fake_cache(tmp_path).missing([0, 1, 2]) == []


def test_encode_walks_batches_across_walks():
    walks = [Walk(np.full((n, 4, 4, 3), 20 * n, np.uint8), np.zeros(n, np.int64),
                  np.r_[-1, np.zeros(n - 1)].astype(np.int64),
                  {"instruction": np.array([3, 0]), "instruction_length": np.array([1])}) for n in (3, 1, 5)]
    one_batch = encode_walks(walks, PixelMeanEncoder(), none_action=6)
    small_batches = encode_walks(walks, PixelMeanEncoder(), none_action=6, batch_frames=2)
    for a, b in zip(one_batch, small_batches):
        assert_same_sum(a.features, b.features, [4 * 4 * 3])  # the pixel mean, in batches of another size
    assert [len(e) for e in one_batch] == [3, 1, 5] and one_batch[1].prev_actions.tolist() == [6]
