"""Probe data sets: rendered with the real env, balanced, labelled from the simulator, reproducible."""

from __future__ import annotations

import json
import math
from dataclasses import replace

import numpy as np
import pytest
from tiny import TINY, tiny_data, tiny_envs

from crl_bench.probes import labels as L
from crl_bench.probes.data import (
    PLACE_OTHER,
    PLACE_POSITIVE,
    ProbeDataError,
    build_probe_data,
    load_probe_data,
    sample_poses,
)
from crl_bench.scenes.house import generate_house


def test_files_manifest_and_real_pixels():
    out, manifest = tiny_data()
    for name in ("room", "free", "place"):
        with np.load(out / f"{name}.npz", allow_pickle=False) as z:  # no pickle anywhere
            assert z["frames"].dtype == np.uint8 and z["frames"].shape[1:] == (64, 64, 3)
    on_disk = json.loads((out / "manifest.json").read_text())
    assert on_disk == manifest
    assert manifest["settings"]["image_size"] == 64 and manifest["settings"]["seed"] == 0
    assert manifest["code_version"].startswith("0.1.0")
    assert "crl-bench probe-data" in manifest["regenerate"]
    _, sets = load_probe_data(out)
    frames = sets["room"]["frames"]
    assert frames.std() > 10  # rendered rooms, not blank images
    assert len({f.tobytes() for f in frames}) == len(frames)  # every pose its own picture
    assert manifest["label_counts"]["room"]["test"]["frames"] == int((sets["room"]["part"] == 2).sum())


def test_room_types_balanced_per_part_and_labels_from_the_houses():
    out, manifest = tiny_data()
    _, sets = load_probe_data(out)
    room = sets["room"]
    for part in range(3):
        counts = np.bincount(room["room_type"][room["part"] == part], minlength=len(L.ROOM_TYPES))
        assert len(set(counts[counts > 0].tolist())) == 1  # the same number of frames of every type present
    assert set(room["house"][room["part"] < 2]) <= set(TINY.val_houses)
    fit, stop = (set(room["house"][room["part"] == k]) for k in (0, 1))
    assert fit and stop and not fit & stop  # early stopping on other houses than fitting
    for i in range(0, len(room["frames"]), 7):
        house = generate_house("test" if room["part"][i] == 2 else "val", int(room["house"][i]))
        x, y, h = room["pose"][i].astype(np.float64)
        assert room["room_type"][i] == L.room_type_at(house, (x, y))
        assert (room["objects"][i] == L.visible_objects(house, (x, y), h)).all()
    free = sets["free"]
    for part in range(3):
        counts = np.bincount(free["free_bin"][free["part"] == part], minlength=5)
        assert (counts == counts[0]).all() and counts[0] > 0


def test_same_place_pairs_are_near_and_the_rest_far():
    out, _ = tiny_data()
    _, sets = load_probe_data(out)
    p = sets["place"]
    assert (p["part"] == 2).all()

    def gap(a, b):
        d = float(np.linalg.norm(p["pose"][a, :2] - p["pose"][b, :2]))
        return d, abs(math.remainder(float(p["pose"][a, 2] - p["pose"][b, 2]), 2 * math.pi))

    for q in np.nonzero(p["role"] == 0)[0]:
        gallery = np.nonzero((p["house"] == p["house"][q]) & (p["role"] > 0))[0]
        (pos,) = [g for g in gallery if p["role"][g] == 1 and p["pair"][g] == p["pair"][q]]
        d, a = gap(q, pos)
        assert d <= PLACE_POSITIVE[0] + 1e-4 and a <= PLACE_POSITIVE[1] + 1e-4
        for g in gallery:
            if g != pos:
                d, a = gap(q, g)
                assert d > PLACE_OTHER[0] or a > PLACE_OTHER[1]


def test_same_seed_same_data_other_seed_other_poses(tmp_path):
    out, manifest = tiny_data()
    again = build_probe_data(tmp_path, TINY, envs=tiny_envs())
    assert again["label_counts"] == manifest["label_counts"]
    _, a = load_probe_data(out)
    _, b = load_probe_data(tmp_path)
    for name in a:
        for key in a[name]:
            assert np.array_equal(a[name][key], b[name][key]), (name, key)
    other = sample_poses(replace(TINY, seed=1))
    assert not np.array_equal(other["room"], sample_poses(TINY)["room"])


def test_named_errors(tmp_path):
    with pytest.raises(ProbeDataError, match="crl-bench probe-data"):
        load_probe_data(tmp_path / "nothing")
    with pytest.raises(ProbeDataError, match="val houses"):
        sample_poses(replace(TINY, val_houses=(99,)))
    with pytest.raises(ProbeDataError, match="renders"):
        build_probe_data(tmp_path / "x", replace(TINY, image_size=32), envs=tiny_envs())
    out, _ = tiny_data()
    bad = tmp_path / "bad"
    bad.mkdir()
    (bad / "manifest.json").write_text((out / "manifest.json").read_text())
    (bad / "room.npz").write_bytes(b"not a zip")
    with pytest.raises(ProbeDataError, match="cannot read"):
        load_probe_data(bad)


def test_the_code_version_is_dirty_for_code_changes_only(tmp_path):
    import subprocess

    from crl_bench.probes.data import code_version

    def git(*args):
        subprocess.run(["git", *args], cwd=tmp_path, check=True, capture_output=True)

    (tmp_path / "crl_bench").mkdir()
    (tmp_path / "crl_bench" / "x.py").write_text("a = 1\n")
    (tmp_path / "leaderboard").mkdir()
    (tmp_path / "leaderboard" / "leaderboard.jsonl").write_text("")
    git("init", "-q")
    git("add", ".")
    git("-c", "user.name=t", "-c", "user.email=t@t", "commit", "-q", "-m", "c")
    clean = code_version(tmp_path)
    assert "+" in clean and not clean.endswith("-dirty")
    (tmp_path / "leaderboard" / "leaderboard.jsonl").write_text('{"row": 1}\n')  # a submission's row
    assert code_version(tmp_path) == clean
    (tmp_path / "crl_bench" / "x.py").write_text("a = 2\n")
    assert code_version(tmp_path) == clean + "-dirty"
