"""ONNX encoders: a file of the contract runs as an encoder (same features as the torch model it
was exported from); each breach of the contract is refused by name before anything runs."""

from __future__ import annotations

import numpy as np
import onnx
import pytest
import torch
from onnx import TensorProto, helper, numpy_helper
from tolerance import accumulation_atol, layer_fan_ins

from crl_bench.checkpoint import CheckpointError, load_encoder
from crl_bench.leaderboard.validate import SubmissionError, check
from crl_bench.models.encoders import make_encoder
from crl_bench.models.onnx_encoder import OnnxEncoder, OnnxEncoderError, check_onnx, export_onnx

SIZE = 16


def _model(batch="B", size=SIZE, opset=17, domain="", out_dims=("B", 4), elem=TensorProto.FLOAT, extra_output=False):
    """Conv(3 -> 4, 3x3) -> Relu -> GlobalAveragePool -> Flatten: (B, 3, S, S) -> (B, 4)."""
    w = numpy_helper.from_array(np.random.default_rng(0).standard_normal((4, 3, 3, 3)).astype(np.float32), "w")
    nodes = [helper.make_node("Conv", ["image", "w"], ["c"], pads=[1, 1, 1, 1], domain=domain),
             helper.make_node("Relu", ["c"], ["r"]), helper.make_node("GlobalAveragePool", ["r"], ["p"]),
             helper.make_node("Flatten", ["p"], ["features"])]
    outputs = [helper.make_tensor_value_info("features", TensorProto.FLOAT, list(out_dims))]
    if extra_output:
        outputs.append(helper.make_tensor_value_info("r", TensorProto.FLOAT, None))
    graph = helper.make_graph(nodes, "enc", [helper.make_tensor_value_info("image", elem, [batch, 3, size, size])],
                              outputs, initializer=[w])
    imports = [helper.make_opsetid("", opset)] + ([helper.make_opsetid(domain, 1)] if domain else [])
    return helper.make_model(graph, opset_imports=imports, ir_version=8)


def _save(model, tmp_path, name="enc.onnx"):
    path = tmp_path / name
    onnx.save_model(model, str(path))
    return path


def _reference(x: torch.Tensor) -> torch.Tensor:
    w = torch.from_numpy(np.random.default_rng(0).standard_normal((4, 3, 3, 3)).astype(np.float32))
    return torch.relu(torch.nn.functional.conv2d(x, w, padding=1)).mean(dim=(2, 3))


def test_a_contract_file_runs_as_an_encoder(tmp_path):
    path = _save(_model(), tmp_path)
    info = check_onnx(path, SIZE)
    assert (info.input_size, info.feature_dim, info.opset) == (SIZE, 4, 17)
    enc = OnnxEncoder(path)
    x = torch.rand(5, 3, SIZE, SIZE, generator=torch.Generator().manual_seed(1))
    ref = _reference(x)
    # a 27-term convolution, then a mean over S*S positions (tests/tolerance.py)
    torch.testing.assert_close(enc(x), ref, rtol=0, atol=accumulation_atol([27, SIZE * SIZE], float(ref.abs().max())))
    assert enc(x[:1]).shape == (1, 4) and list(enc.parameters()) == []
    loaded, manifest = load_encoder(path)
    assert manifest["architecture"] == "onnx" and manifest["feature_dim"] == 4 and manifest["input_size"] == SIZE
    sub = check(path, input_sizes=(SIZE,))
    assert sub.architecture == "onnx" and sub.sha256 == info.sha256


def test_an_exported_registered_encoder_gives_its_own_features(tmp_path):
    torch.manual_seed(0)
    enc = make_encoder("small_cnn", 64).eval()
    path = export_onnx(enc, tmp_path / "small_cnn.onnx", 64)
    x = torch.rand(3, 3, 64, 64, generator=torch.Generator().manual_seed(2))
    with torch.no_grad():
        ref = enc(x)
    atol = accumulation_atol(layer_fan_ins(enc), float(ref.abs().max()))
    torch.testing.assert_close(OnnxEncoder(path)(x), ref, rtol=0, atol=atol)


def _external(tmp_path):
    model = _model()
    w = model.graph.initializer[0]
    w.ClearField("raw_data")
    w.data_location = TensorProto.EXTERNAL
    w.external_data.add(key="location", value="../../../../etc/passwd")
    return model


def _local_function(tmp_path):
    model = _model()
    model.functions.append(helper.make_function("mine", "f", ["a"], ["b"], [helper.make_node("Relu", ["a"], ["b"])],
                                                [helper.make_opsetid("", 17)]))
    return model


def _subgraph(tmp_path):
    model = _model()
    branch = helper.make_graph([helper.make_node("Identity", ["r"], ["q"])], "b", [],
                               [helper.make_tensor_value_info("q", TensorProto.FLOAT, None)])
    model.graph.node.append(helper.make_node("If", ["cond"], ["z"], then_branch=branch, else_branch=branch))
    return model


def _random_op(tmp_path):
    model = _model()
    model.graph.node.append(helper.make_node("RandomNormalLike", ["p"], ["noise"]))
    return model


def _then(model, *nodes):
    """``model`` with its output renamed ``f`` and ``nodes`` computing ``features`` from it."""
    model.graph.node[-1].output[0] = "f"
    model.graph.node.extend(nodes)
    return model


@pytest.mark.parametrize("make, match", [
    (_random_op, "operators an encoder does not need .RandomNormalLike."),
    (_external, "outside the file"),
    (lambda t: _model(domain="com.example.custom"), "outside the default ONNX domain"),
    (lambda t: _model(opset=9), "opset 9"),
    (lambda t: _model(batch=2), "fixes the batch"),
    (lambda t: _model(size=32), "32"),
    (lambda t: _model(elem=TensorProto.UINT8), "must be float32"),
    (lambda t: _model(out_dims=("B", "D")), "fixed feature size"),
    (lambda t: _model(extra_output=True), "2 output"),
    (_local_function, "model-local functions"),
    (_subgraph, "subgraph"),
])
def test_a_breach_of_the_contract_is_refused_by_name(tmp_path, make, match):
    path = _save(make(tmp_path), tmp_path)
    with pytest.raises(OnnxEncoderError, match=match):
        check_onnx(path, SIZE)
    with pytest.raises(SubmissionError, match=match):
        check(path, input_sizes=(SIZE,))
    if match != "32":  # any size loads; the suite's size is the submission check's
        with pytest.raises(CheckpointError):
            load_encoder(path)


def test_files_that_are_no_model_or_the_wrong_size_are_refused(tmp_path):
    junk = tmp_path / "junk.onnx"
    junk.write_bytes(b"\x08\x07garbage" * 10)
    with pytest.raises(OnnxEncoderError, match="not an ONNX model"):
        check_onnx(junk)
    with pytest.raises(SubmissionError, match="not one the suite renders"):
        check(_save(_model(), tmp_path), input_sizes=(64,))


@pytest.mark.parametrize("nodes, match", [
    # the batch's mean subtracted: a frame's features depend on the other frames in its batch
    ([helper.make_node("ReduceMean", ["f"], ["m"], axes=[0], keepdims=1), helper.make_node("Sub", ["f", "m"],
                                                                                             ["features"])],
     "change with the batch"),
    # log of a ReLU's output: -inf on a black frame (a bias-free conv of zeros is exactly 0)
    ([helper.make_node("Log", ["f"], ["features"])], "non-finite features"),
])
def test_a_model_that_runs_badly_is_refused_by_name(tmp_path, nodes, match):
    with pytest.raises(SubmissionError, match=match):
        check(_save(_then(_model(), *nodes), tmp_path), input_sizes=(SIZE,))


def test_a_model_over_the_time_budget_is_refused(tmp_path):
    from crl_bench.leaderboard.validate import check_onnx_submission

    path = _save(_model(), tmp_path)
    assert check_onnx_submission(path, (SIZE,)).architecture == "onnx"  # within the default budget
    with pytest.raises(SubmissionError, match="over the 0 ms budget"):
        check_onnx_submission(path, (SIZE,), frame_budget_s=1e-9)


def test_a_model_over_the_memory_cap_is_refused_by_name(tmp_path):
    from crl_bench.models.onnx_encoder import MAX_BATCH, MEMORY_CAP_BYTES

    # the image tiled R times along its channels, then averaged to one feature: R * 3 * S * S floats a frame
    repeats = 16384
    per_frame = repeats * 3 * SIZE * SIZE * 4
    assert per_frame * MAX_BATCH > MEMORY_CAP_BYTES > per_frame * 8  # over the cap only at the largest batch
    model = helper.make_model(helper.make_graph(
        [helper.make_node("Tile", ["image", "repeats"], ["t"]), helper.make_node("GlobalAveragePool", ["t"], ["p"]),
         helper.make_node("ReduceMean", ["p"], ["m"], axes=[1], keepdims=1),
         helper.make_node("Flatten", ["m"], ["features"])], "tiled",
        [helper.make_tensor_value_info("image", TensorProto.FLOAT, ["B", 3, SIZE, SIZE])],
        [helper.make_tensor_value_info("features", TensorProto.FLOAT, ["B", 1])],
        initializer=[numpy_helper.from_array(np.array([1, repeats, 1, 1], np.int64), "repeats")]),
        opset_imports=[helper.make_opsetid("", 17)], ir_version=8)
    path = _save(model, tmp_path)
    x = torch.rand(2, 3, SIZE, SIZE, generator=torch.Generator().manual_seed(0))
    torch.testing.assert_close(OnnxEncoder(path)(x)[:, 0], x.mean(dim=(1, 2, 3)))  # within the cap: it runs
    with pytest.raises(SubmissionError, match=r"needs more than the 2 GiB .* for a batch of 64 frames"):
        check(path, input_sizes=(SIZE,))


def test_batches_over_the_largest_are_split_with_the_same_features(tmp_path):
    from crl_bench.models.onnx_encoder import MAX_BATCH

    enc = OnnxEncoder(_save(_model(), tmp_path))
    session, seen = enc.session, []

    class Counting:  # the session, noting the batch of each call
        def run(self, names, feeds):
            seen.append(len(next(iter(feeds.values()))))
            return session.run(names, feeds)

    enc.session = Counting()
    x = torch.rand(MAX_BATCH * 2 + 3, 3, SIZE, SIZE, generator=torch.Generator().manual_seed(2))
    whole = enc(x)
    assert seen == [MAX_BATCH, MAX_BATCH, 3]
    assert whole.shape == (len(x), 4) and enc(x[:0]).shape == (0, 4)
    ref = _reference(x)
    # each frame's features as the torch reference computes them (tests/tolerance.py), whichever call it was in
    torch.testing.assert_close(whole, ref, rtol=0, atol=accumulation_atol([27, SIZE * SIZE], float(ref.abs().max())))


def test_every_registered_encoder_exports_within_the_allowed_operators(tmp_path):
    from crl_bench.models.encoders import ENCODERS
    from crl_bench.models.onnx_encoder import ALLOWED_OPS

    for name in ENCODERS:
        path = export_onnx(make_encoder(name, 64).eval(), tmp_path / f"{name}.onnx", 64)
        assert {n.op_type for n in onnx.load(str(path)).graph.node} <= ALLOWED_OPS, name
