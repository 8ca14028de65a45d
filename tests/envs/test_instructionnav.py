"""CRL-InstructionNav-v0: the oracle walks the reference path (nDTW ~ 1), the instructions are
deterministic and name only rooms and furniture the path really passes (checked against the house),
the vocabulary is the train split's, and a random agent fails. Real envs, real pixels."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from conftest import shared_env
from tolerance import elementwise_atol

from crl_bench import metrics
from crl_bench.envs.episodes import load_episodes
from crl_bench.harness.evaluate import OracleAgent, RandomAgent, evaluate, summarize
from crl_bench.instructions.generate import (
    LANDMARK_DISTANCE,
    OBJECT_WORDS,
    ROOM_WORDS,
    VIEW_DISTANCE,
    describe_path,
)
from crl_bench.instructions.vocab import UNK, Vocabulary, tokenize
from crl_bench.scenes.house import generate_house
from crl_bench.tasks.instructionnav import MAX_INSTRUCTION_TOKENS, VOCAB_FILE, InstructionNavEnv, load_vocabulary
from crl_bench.tasks.objectnav import VIEW_POINT_RADIUS

EPISODES = [0, 30, 61, 95]
"""The val_unseen episodes the env tests play (four houses)."""


def _env():
    return shared_env("CRL-InstructionNav-v0", split="val_unseen")  # the env test_tasks uses too


def _house(e):
    return generate_house(InstructionNavEnv.scene_split_of(e.split), e.house_index)


def _dedup(positions):
    out = [positions[0]]
    for p in positions[1:]:
        if p != out[-1]:
            out.append(p)
    return out


def test_oracle_succeeds_and_follows_the_reference_path_on_val_unseen():
    env = _env()
    records = evaluate(env, OracleAgent(env), EPISODES, progress=False)
    eps = env.unwrapped.fixed_episodes
    for r, k in zip(records, EPISODES):
        assert r.success == 1.0 and r.oracle_success == 1.0, r
        assert r.ndtw >= 0.95 and r.sdtw == r.ndtw, r
        assert r.spl >= 0.8 and r.distance_to_goal < InstructionNavEnv.ORACLE_GOAL_RADIUS
        # the env's incremental nDTW is the definition's, recomputed from the logged positions
        ref = eps[k].reference_path
        path = _dedup(r.positions)
        d = metrics.dtw(path, ref)
        # float32 rows against float64: a warping path of at most len(path) + len(ref) cells, each a
        # distance and a sum (5 operations), then exp(-DTW / (|R| d_th)) (tests/tolerance.py)
        d_th = InstructionNavEnv.SUCCESS_DISTANCE
        tol = elementwise_atol(5 * (len(path) + len(ref)), max(d, 1.0)) / (len(ref) * d_th)
        assert r.ndtw == pytest.approx(metrics.ndtw(d, len(ref), InstructionNavEnv.SUCCESS_DISTANCE),
                                       abs=tol + elementwise_atol(3, 1.0))
    s = summarize(records)
    assert set(s) == set(InstructionNavEnv.METRICS)


def test_random_agent_fails_and_strays_from_the_path():
    env = _env()
    s = summarize(evaluate(env, RandomAgent(seed=0), EPISODES, progress=False))
    assert s["success"] < 1.0 and s["ndtw"] < 0.6, s


def test_observations_hold_the_tokenized_instruction():
    env = _env()
    obs, _ = env.reset(options={"episode_index": EPISODES[1]})
    ep = env.unwrapped.current_episodes[0]
    ids, n = obs["instruction"], obs["instruction_length"]
    assert ids.shape == (1, MAX_INSTRUCTION_TOKENS) and ids.dtype == torch.int64 and n.shape == (1, 1)
    assert int(n[0, 0]) == len(tokenize(ep.goal["instruction"])) and bool((ids[0, int(n[0, 0]):] == 0).all())
    assert load_vocabulary().decode(ids[0]) == " ".join(tokenize(ep.goal["instruction"]))
    assert env.unwrapped.single_observation_space["instruction"].contains(ids[0].numpy())


def test_instructions_are_deterministic_per_seed():
    e = load_episodes("instructionnav", "val_unseen")[0]
    house, path = _house(e), np.array(e.reference_path)
    again = describe_path(house, path, e.start_heading, e.goal["object_id"], e.goal["instruction_seed"])
    assert again.text == e.goal["instruction"]  # regenerates from the episode file exactly
    assert list(again.rooms) == e.goal["rooms"] and list(again.landmarks) == e.goal["landmarks"]
    texts = {describe_path(house, path, e.start_heading, e.goal["object_id"], s).text for s in range(6)}
    assert len(texts) >= 4  # the seed varies the wording


def _mentions(text: str, words: dict[str, tuple[str, ...]]) -> list[str]:
    """The keys whose phrases occur in ``text``, longest phrase first, each occurrence once."""
    tokens = tokenize(text)
    phrases = sorted(((tuple(p.split()), key) for key, ps in words.items() for p in ps), key=lambda t: -len(t[0]))
    out, i = [], 0
    while i < len(tokens):
        hit = next(((p, key) for p, key in phrases if tuple(tokens[i:i + len(p)]) == p), None)
        if hit:
            out.append(hit[1])
            i += len(hit[0])
        else:
            i += 1
    return out


def _footprint_distance(obj, pts: np.ndarray) -> np.ndarray:
    (ox, oy), (ex, ey) = obj.position, obj.half_extent
    dx = np.maximum(np.abs(pts[:, 0] - ox) - ex, 0.0)
    dy = np.maximum(np.abs(pts[:, 1] - oy) - ey, 0.0)
    return np.hypot(dx, dy)


def _wall_between(house, a, b) -> bool:
    ts = np.linspace(0.0, 1.0, 64)[:, None]
    pts = np.asarray(a)[None] + ts * (np.asarray(b) - np.asarray(a))[None]
    cells = np.floor(pts[:, ::-1] / house.config.grid_resolution).astype(int)
    return not house.wall_free[cells[:, 0], cells[:, 1]].all()


def test_instructions_name_only_rooms_and_objects_the_path_passes():
    eps = load_episodes("instructionnav", "val_unseen")[:40]
    for e in eps:
        house, path, text = _house(e), np.array(e.reference_path), e.goal["instruction"]
        visited = [house.room_at(p) for p in path]
        rooms = [r for k, r in enumerate(visited) if k == 0 or r != visited[k - 1]]
        assert e.goal["rooms"] == rooms and len(rooms) >= 2  # starts and stops in different rooms
        types = {house.rooms[r].type for r in rooms}
        for named in _mentions(text, ROOM_WORDS):
            assert named in types, (e.episode_id, named, text)
        landmarks = [house.objects[i] for i in e.goal["landmarks"]]
        assert sorted(_mentions(text, OBJECT_WORDS)) == sorted(o.category for o in landmarks), (e.episode_id, text)
        goal = landmarks[-1]
        assert goal.id == e.goal["object_id"] and goal.room_id == rooms[-1]
        assert _footprint_distance(goal, np.array([e.goal["position"]]))[0] <= VIEW_POINT_RADIUS + 1e-6
        for obj in landmarks[:-1]:  # passed on the way: close to the path, in its rooms, not behind a wall
            dist = _footprint_distance(obj, path)
            assert dist.min() <= LANDMARK_DISTANCE + 1e-6 and obj.room_id in rooms, (e.episode_id, obj)
            seen = [k for k in range(int(dist.argmin()) + 1) if dist[k] <= VIEW_DISTANCE]
            lo, hi = np.subtract(obj.position, obj.half_extent), np.add(obj.position, obj.half_extent)
            nearest = [np.clip(path[k], lo, hi) for k in seen]
            assert any(not _wall_between(house, path[k], q) for k, q in zip(seen, nearest)), (e.episode_id, obj)


def test_vocabulary_is_the_train_splits_and_covers_the_val_splits():
    train = load_episodes("instructionnav", "train")
    built = Vocabulary.build(e.goal["instruction"] for e in train)
    assert VOCAB_FILE.read_text() == built.to_json(built_from="tasks/instructionnav/train.json")
    vocab = load_vocabulary()
    for split in ("val_seen", "val_unseen"):
        ids = [i for e in load_episodes("instructionnav", split) for i in vocab.ids(e.goal["instruction"])]
        assert ids.count(vocab.tokens.index(UNK)) <= 0.01 * len(ids), split
    assert max(len(tokenize(e.goal["instruction"])) for e in train) <= MAX_INSTRUCTION_TOKENS


def test_val_seen_is_new_episodes_in_train_houses():
    train = load_episodes("instructionnav", "train")
    seen = load_episodes("instructionnav", "val_seen")
    assert {e.house_index for e in seen} <= {e.house_index for e in train}
    key = lambda e: (e.house_index, e.start_position, tuple(e.goal["position"]))  # noqa: E731
    assert not {key(e) for e in seen} & {key(e) for e in train}
    assert {InstructionNavEnv.scene_split_of(s) for s in ("train", "val_seen", "val_unseen")} == {"train", "val"}


def test_random_episodes_get_a_reference_path_and_an_instruction():
    env = shared_env("CRL-InstructionNav-v0", split="val_unseen", episodes="random", image_size=32)
    obs, _ = env.reset(seed=0)
    ep = env.unwrapped.current_episodes[0]
    assert ep.goal["instruction"] and len(ep.reference_path) >= 2
    assert int(obs["instruction_length"][0, 0]) == len(tokenize(ep.goal["instruction"]))
    lo, hi = InstructionNavEnv.EPISODE_DISTANCE_RANGE
    assert lo - 0.05 <= float(env.unwrapped.start_distance[0]) <= hi + 0.05
