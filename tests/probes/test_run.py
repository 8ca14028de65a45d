"""``crl-bench probe`` end to end on the tiny rendered data: tables, grids, identical reruns, named errors."""

from __future__ import annotations

import json

import pytest
import torch
from test_imagefolder import make_folder
from tiny import TINY, tiny_data

from crl_bench.checkpoint import save_encoder
from crl_bench.cli import main
from crl_bench.models.encoders import make_encoder
from crl_bench.probes.run import ProbeError, resolve_encoder_dir, run_probe


def checkpoint(path, seed: int, size: int = 64, method: str = "crl"):
    torch.manual_seed(100 + seed)
    save_encoder(path, make_encoder("small_cnn", size), {"method": method, "config": {"seed": seed}})
    return path


@pytest.fixture(scope="module")
def encoders(tmp_path_factory):
    root = tmp_path_factory.mktemp("encoders")
    run = root / "run-s1"  # a run directory: the checkpoint lies under encoder/
    checkpoint(run / "encoder", 1)
    return [checkpoint(root / "crl-s0", 0), run]


def test_cli_probe_writes_tables_and_grids(encoders, tmp_path, capsys):
    data_dir, _ = tiny_data()
    photos = make_folder(tmp_path / "photos", per_class=5)
    out = tmp_path / "out"
    rc = main(["probe", "--encoders", *map(str, encoders), "--data-dir", str(data_dir), "--out", str(out),
               "--image-folder", str(photos), "--random-init-seeds", "2", "--bootstrap", "50"])
    assert rc == 0
    text = capsys.readouterr().out
    assert "| random-init | 2 |" in text and "| crl | 2 |" in text and "gap to random-init" in text
    assert "images top-1" in text
    data = json.loads((out / "probe_results.json").read_text())
    assert set(data["aggregate"]["crl"]) == {"room_type", "objects", "free_space", "same_place", "images"}
    assert set(data["gaps"]["crl"]) == {"room_type", "objects", "free_space", "same_place", "images"}
    assert data["data"]["settings"]["image_size"] == 64
    assert len(data["encoders"]) == 4
    assert (out / "probe_results.md").read_text().startswith("| method |")
    assert "gap_to_random_init" in (out / "probe_results.csv").read_text()
    grids = sorted(p.name for p in (out / "nn_grids").glob("*.png"))
    assert grids == ["crl-s0.png", "crl-s1.png", "random-init-s0.png", "random-init-s1.png"]


def test_same_seed_same_probe_numbers(encoders, tmp_path):
    data_dir, _ = tiny_data()
    a = run_probe(encoders[:1], tmp_path / "a", data_dir, random_init_seeds=1, n_boot=20, grids=False)
    b = run_probe(encoders[:1], tmp_path / "b", data_dir, random_init_seeds=1, n_boot=20, grids=False)
    ja, jb = (json.loads((tmp_path / d / "probe_results.json").read_text()) for d in "ab")
    assert ja["aggregate"] == jb["aggregate"] and ja["gaps"] == jb["gaps"]
    assert a["markdown"] == b["markdown"]


def test_named_errors(encoders, tmp_path, capsys):
    data_dir, _ = tiny_data()
    big = checkpoint(tmp_path / "big", 0, size=96)
    with pytest.raises(ProbeError, match="takes 96 px input but the probe data .* has 64 px"):
        run_probe([big], tmp_path / "o", data_dir, random_init_seeds=0)
    with pytest.raises(ProbeError, match="not an encoder checkpoint"):
        resolve_encoder_dir(tmp_path)
    with pytest.raises(ProbeError, match="nothing to probe"):
        run_probe([], tmp_path / "o", data_dir, random_init_seeds=0)
    rc = main(["probe", "--encoders", str(encoders[0]), "--data-dir", str(data_dir), "--out", str(tmp_path / "o"),
               "--image-folder", str(tmp_path / "no-such-folder")])
    assert rc == 2
    assert "image folder" in capsys.readouterr().err


def test_an_encoder_with_non_finite_features_is_refused_before_any_probe(tmp_path):
    import onnx
    from onnx import TensorProto, helper

    data_dir, _ = tiny_data()
    size = TINY.image_size
    nodes = [helper.make_node("GlobalAveragePool", ["image"], ["p"]), helper.make_node("Flatten", ["p"], ["f"]),
             helper.make_node("Sub", ["f", "f"], ["z"]), helper.make_node("Log", ["z"], ["features"])]  # log 0
    graph = helper.make_graph(nodes, "enc", [helper.make_tensor_value_info("image", TensorProto.FLOAT,
                                                                           ["B", 3, size, size])],
                              [helper.make_tensor_value_info("features", TensorProto.FLOAT, ["B", 3])])
    path = tmp_path / "inf.onnx"
    onnx.save_model(helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)], ir_version=8), str(path))
    with pytest.raises(ProbeError, match="non-finite features on .* frames of the probe set"):
        run_probe([path], tmp_path / "o", data_dir, random_init_seeds=0, grids=False)
    assert not (tmp_path / "o" / "probe_results.json").exists()
