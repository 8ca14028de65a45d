"""Tests for crl_bench.checkpoint: encoder round trips, every corruption case, trainer state files."""

from __future__ import annotations

import hashlib
import json
import os

import numpy as np
import pytest
import torch
from safetensors.torch import load as st_load
from safetensors.torch import save as st_save

from crl_bench import checkpoint as ckpt
from crl_bench.checkpoint import (
    ENCODER_FILE,
    MANIFEST_FILE,
    REQUIRED_MANIFEST_FIELDS,
    CheckpointError,
    atomic_write_bytes,
    load_encoder,
    load_state,
    save_encoder,
    save_state,
)
from crl_bench.models.encoders import ENCODERS, make_encoder
from crl_bench.rl.ppo_math import RunningMeanStd


def _save_small(tmp_path, **extra):
    torch.manual_seed(1)
    enc = make_encoder("small_cnn", 64)
    d = tmp_path / "ckpt"
    save_encoder(d, enc, {"method": "crl", "config": {"lr": 1e-4}, "frames_seen": 123, **extra})
    return enc, d


def _rewrite_tensors(d, tensors):
    """Replace the tensor file and keep the manifest's hash consistent with it."""
    blob = st_save(tensors)
    (d / ENCODER_FILE).write_bytes(blob)
    m = json.loads((d / MANIFEST_FILE).read_text())
    m["encoder_sha256"] = hashlib.sha256(blob).hexdigest()
    (d / MANIFEST_FILE).write_text(json.dumps(m))


def _edit_manifest(d, fn):
    m = json.loads((d / MANIFEST_FILE).read_text())
    fn(m)
    (d / MANIFEST_FILE).write_text(json.dumps(m))


@pytest.mark.parametrize("name", sorted(ENCODERS))
def test_round_trip_identical_outputs(tmp_path, name, monkeypatch):
    torch.manual_seed(0)
    enc = make_encoder(name, 64).eval()
    manifest = save_encoder(tmp_path, enc, {"method": "test", "config": {"a": [1, 2]}, "authors": "me"})
    # loading must never unpickle
    monkeypatch.setattr(torch, "load", lambda *a, **k: pytest.fail("torch.load used"))
    loaded, m = load_encoder(tmp_path)
    assert m == manifest
    assert m["architecture"] == name and m["input_size"] == 64 and m["feature_dim"] == enc.feature_dim
    assert m["authors"] == "me" and m["format_version"] == ckpt.FORMAT_VERSION
    assert set(REQUIRED_MANIFEST_FIELDS) <= set(m)
    assert not loaded.training
    x = torch.rand(1, 3, 64, 64)
    with torch.no_grad():
        assert torch.equal(enc(x), loaded(x))
    assert sorted(os.listdir(tmp_path)) == [ENCODER_FILE, MANIFEST_FILE]  # no temp files left


def test_manifest_contents(tmp_path):
    enc, d = _save_small(tmp_path)
    m = json.loads((d / MANIFEST_FILE).read_text())
    assert m["method"] == "crl" and m["config"] == {"lr": 1e-4} and m["frames_seen"] == 123
    assert m["normalization"] == {"mean": [0.5] * 3, "std": [0.5] * 3}
    assert isinstance(m["code_version"], str)
    assert m["encoder_sha256"] == hashlib.sha256((d / ENCODER_FILE).read_bytes()).hexdigest()


def test_save_encoder_rejects_bad_manifests(tmp_path):
    enc = make_encoder("small_cnn", 64)
    with pytest.raises(ValueError, match="method"):
        save_encoder(tmp_path, enc, {})
    with pytest.raises(ValueError, match="feature_dim"):
        save_encoder(tmp_path, enc, {"method": "x", "feature_dim": 7})
    with pytest.raises(ValueError, match="JSON"):
        save_encoder(tmp_path, enc, {"method": "x", "config": {"f": object()}})
    bare = type(enc)(64)  # not built by make_encoder: no registry name
    with pytest.raises(ValueError, match="architecture"):
        save_encoder(tmp_path, bare, {"method": "x"})


@pytest.mark.parametrize("missing", [MANIFEST_FILE, ENCODER_FILE])
def test_missing_file(tmp_path, missing):
    _, d = _save_small(tmp_path)
    (d / missing).unlink()
    with pytest.raises(CheckpointError, match=missing.replace(".", r"\.")):
        load_encoder(d)


def test_manifest_not_json(tmp_path):
    _, d = _save_small(tmp_path)
    (d / MANIFEST_FILE).write_text("{not json")
    with pytest.raises(CheckpointError, match="not valid JSON"):
        load_encoder(d)
    (d / MANIFEST_FILE).write_text("[1, 2]")
    with pytest.raises(CheckpointError, match="JSON object"):
        load_encoder(d)


@pytest.mark.parametrize("field", REQUIRED_MANIFEST_FIELDS)
def test_missing_manifest_field(tmp_path, field):
    _, d = _save_small(tmp_path)
    _edit_manifest(d, lambda m: m.pop(field))
    with pytest.raises(CheckpointError, match=f"missing manifest field '{field}'"):
        load_encoder(d)


@pytest.mark.parametrize(
    "field,value,match",
    [
        ("input_size", "64", "input_size"),
        ("input_size", 8, "input_size"),
        ("feature_dim", 999, "feature_dim"),
        ("format_version", 99, "format_version"),
        ("normalization", {"mean": [0.5, 0.5], "std": [0.5] * 3}, "normalization.mean"),
        ("normalization", {"mean": [0.1] * 3, "std": [0.5] * 3}, "normalization.mean"),
        ("config", [], "config"),
    ],
)
def test_bad_manifest_values(tmp_path, field, value, match):
    _, d = _save_small(tmp_path)
    _edit_manifest(d, lambda m: m.__setitem__(field, value))
    with pytest.raises(CheckpointError, match=match):
        load_encoder(d)


def test_unknown_architecture(tmp_path):
    _, d = _save_small(tmp_path)
    _edit_manifest(d, lambda m: m.__setitem__("architecture", "vit_huge"))
    with pytest.raises(CheckpointError, match="unknown architecture 'vit_huge'.*small_cnn"):
        load_encoder(d)


@pytest.mark.parametrize("how", ["header", "truncated", "empty"])
def test_corrupt_safetensors(tmp_path, how):
    _, d = _save_small(tmp_path)
    p = d / ENCODER_FILE
    blob = p.read_bytes()
    if how == "header":
        blob = blob[:8] + b"\x00garbage" + blob[16:]
    elif how == "truncated":
        blob = blob[: len(blob) // 2]
    else:
        blob = b""
    p.write_bytes(blob)
    with pytest.raises(CheckpointError, match="corrupt"):
        load_encoder(d)


def test_changed_tensor_bytes_fail_hash(tmp_path):
    _, d = _save_small(tmp_path)
    p = d / ENCODER_FILE
    tensors = st_load(p.read_bytes())
    tensors["fc.bias"] = tensors["fc.bias"] + 1.0
    p.write_bytes(st_save(tensors))  # a valid file, but not the one the manifest describes
    with pytest.raises(CheckpointError, match="sha256"):
        load_encoder(d)


def test_tensor_shape_mismatch_names_tensor(tmp_path):
    _, d = _save_small(tmp_path)
    tensors = st_load((d / ENCODER_FILE).read_bytes())
    tensors["fc.weight"] = torch.zeros(256, 10)
    _rewrite_tensors(d, tensors)
    with pytest.raises(CheckpointError, match=r"'fc\.weight' has shape \(256, 10\).*\(256, 1024\)"):
        load_encoder(d)


def test_missing_and_unexpected_tensor(tmp_path):
    _, d = _save_small(tmp_path)
    tensors = st_load((d / ENCODER_FILE).read_bytes())
    tensors["extra.weight"] = torch.zeros(2)
    _rewrite_tensors(d, tensors)
    with pytest.raises(CheckpointError, match="unexpected tensor 'extra.weight'"):
        load_encoder(d)
    del tensors["extra.weight"], tensors["conv.0.bias"]
    _rewrite_tensors(d, tensors)
    with pytest.raises(CheckpointError, match="missing tensor 'conv.0.bias'"):
        load_encoder(d)


def test_wrong_dtype(tmp_path):
    _, d = _save_small(tmp_path)
    tensors = st_load((d / ENCODER_FILE).read_bytes())
    tensors["fc.bias"] = torch.zeros(256, dtype=torch.int32)
    _rewrite_tensors(d, tensors)
    with pytest.raises(CheckpointError, match="'fc.bias' has dtype"):
        load_encoder(d)


@pytest.mark.parametrize("bad", [float("nan"), float("inf")])
def test_non_finite_values(tmp_path, bad):
    enc = make_encoder("small_cnn", 64)
    with torch.no_grad():
        enc.conv[2].weight[0, 0, 0, 0] = bad
    save_encoder(tmp_path, enc, {"method": "crl"})
    with pytest.raises(CheckpointError, match=r"'conv\.2\.weight' has non-finite"):
        load_encoder(tmp_path)


def test_normalization_buffer_disagrees_with_manifest(tmp_path):
    _, d = _save_small(tmp_path)
    tensors = st_load((d / ENCODER_FILE).read_bytes())
    tensors["std"] = torch.full((1, 3, 1, 1), 0.25)
    _rewrite_tensors(d, tensors)
    with pytest.raises(CheckpointError, match="normalization.std"):
        load_encoder(d)


def test_load_without_hash_field_still_validates(tmp_path):
    enc, d = _save_small(tmp_path)
    _edit_manifest(d, lambda m: m.pop("encoder_sha256"))
    loaded, _ = load_encoder(d)
    x = torch.rand(2, 3, 64, 64)
    with torch.no_grad():
        assert torch.equal(enc.eval()(x), loaded(x))


# ----------------------------------------------------------------------------- atomic writes


def test_atomic_write_failure_keeps_old_file(tmp_path, monkeypatch):
    p = tmp_path / "sub" / "f.bin"
    atomic_write_bytes(p, b"old")
    assert p.read_bytes() == b"old"

    def boom(src, dst):
        raise OSError("disk full")

    monkeypatch.setattr(ckpt.os, "replace", boom)
    with pytest.raises(OSError, match="disk full"):
        atomic_write_bytes(p, b"new")
    monkeypatch.undo()
    assert p.read_bytes() == b"old"
    assert os.listdir(p.parent) == ["f.bin"]  # the temp file was removed


# ----------------------------------------------------------------------------- trainer state


def test_save_state_round_trips_model_optimizer_and_scalars(tmp_path):
    torch.manual_seed(0)
    model = torch.nn.Linear(4, 2)
    opt = torch.optim.Adam(model.parameters(), lr=1e-3, eps=1e-5)
    model(torch.randn(8, 4)).pow(2).sum().backward()
    opt.step()
    rms = RunningMeanStd((3,))
    rms.update(torch.randn(5, 3))
    state = {
        "model": model.state_dict(),
        "optim": opt.state_dict(),
        "rms": rms.state_dict(),
        "misc": {"tuple": (1, 2.5, None, True), "arr": np.arange(3), "name": "crl", 7: "int key"},
    }
    path = tmp_path / "trainer.safetensors"
    save_state(path, state, meta={"step": 10, "config": {"gamma": 0.99}})
    loaded, meta = load_state(path)
    assert meta == {"step": 10, "config": {"gamma": 0.99}}
    assert loaded["misc"]["tuple"] == (1, 2.5, None, True)
    assert loaded["misc"][7] == "int key" and loaded["misc"]["name"] == "crl"
    np.testing.assert_array_equal(loaded["misc"]["arr"], np.arange(3))
    assert set(loaded["optim"]["state"]) == set(opt.state_dict()["state"])  # int param ids kept

    model2 = torch.nn.Linear(4, 2)
    opt2 = torch.optim.Adam(model2.parameters(), lr=1.0)
    model2.load_state_dict(loaded["model"])
    opt2.load_state_dict(loaded["optim"])
    assert opt2.param_groups[0]["lr"] == 1e-3 and opt2.param_groups[0]["eps"] == 1e-5
    rms2 = RunningMeanStd((3,))
    rms2.load_state_dict(loaded["rms"])
    assert torch.equal(rms2.mean, rms.mean)  # exact: a saved and loaded copy

    # one more identical step on both gives identical parameters
    x = torch.randn(8, 4)
    for m, o in ((model, opt), (model2, opt2)):
        o.zero_grad()
        m(x).pow(2).sum().backward()
        o.step()
    for a, b in zip(model.parameters(), model2.parameters(), strict=True):
        assert torch.equal(a, b)


def test_save_state_rejects_unsupported_values(tmp_path):
    with pytest.raises(ValueError, match="unsupported"):
        save_state(tmp_path / "s.safetensors", {"f": object()})


def test_load_state_errors(tmp_path):
    with pytest.raises(CheckpointError, match="missing"):
        load_state(tmp_path / "nope.safetensors")
    p = tmp_path / "bad.safetensors"
    p.write_bytes(b"\x05\x00\x00\x00\x00\x00\x00\x00{bad}")
    with pytest.raises(CheckpointError, match="corrupt"):
        load_state(p)
    p.write_bytes(st_save({"a": torch.zeros(1)}))
    with pytest.raises(CheckpointError, match="not a crl_bench state file"):
        load_state(p)
