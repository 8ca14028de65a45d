"""Encoders of any architecture as ONNX files: checked without running anything, then run by
onnxruntime on the CPU behind the encoder interface (frozen; no submitted code runs).

The contract of an ONNX encoder (:func:`check_onnx`, every breach a :class:`OnnxEncoderError`
naming it and the fix):

- one file, at most :data:`MAX_BYTES`, with every weight inside it: no external data (ONNX's
  external-data references are how path-traversal and file-overwrite bugs of ONNX loaders were
  reached, so a file that names one is refused before any runtime sees it, and the runtime is given
  the model's bytes, never a path);
- operators of the default ONNX domain only (no custom or contrib operators, no model-local
  functions), each in :data:`ALLOWED_OPS`, at an opset in :data:`OPSETS`;
- one input ``(B, 3, S, S)`` float32 RGB in ``[0, 1]`` (the model normalises as it was trained),
  its batch dimension symbolic, ``S`` the suite's image size; one output ``(B, D)`` float32.

:class:`OnnxEncoder` then computes features with onnxruntime (one thread, the CPU provider), as a
``torch.nn.Module`` with the attributes the harness reads (``feature_dim``, ``in_size``,
``architecture``), so probes and frozen-encoder agents use it as any registered encoder. Its memory
is capped: onnxruntime holds weights and activations of a process's ONNX encoders in one arena of at
most :data:`MEMORY_CAP_BYTES` (an allocation past it fails, and the encoder says so), and no call
sees more than :data:`MAX_BATCH` frames, so what a model needs at that batch, checked when it is
submitted (:func:`crl_bench.leaderboard.validate.check_onnx_submission`), is what it ever needs.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from torch import nn

from crl_bench.files import NamedError

MAX_BYTES = 512 * 2**20
"""Largest ONNX file accepted (a ResNet50 is ~100 MB)."""
OPSETS = (13, 21)
"""The default domain's opset versions accepted (inclusive; what the pinned onnxruntime runs)."""
DEFAULT_DOMAINS = ("", "ai.onnx")
"""The default ONNX operator domain's names."""
ALLOWED_OPS = frozenset("""
    Abs Acos Add And ArgMax ArgMin Asin Atan AveragePool BatchNormalization Cast CastLike Ceil Celu Clip
    Concat Constant ConstantOfShape Conv ConvTranspose Cos CumSum DepthToSpace Div Dropout Einsum Elu Equal Erf
    Exp Expand Flatten Floor Gather GatherElements GatherND Gelu Gemm GlobalAveragePool GlobalMaxPool Greater
    GreaterOrEqual GroupNormalization HardSigmoid HardSwish Identity InstanceNormalization LayerNormalization
    LeakyRelu Less LessOrEqual Log LogSoftmax LRN MatMul Max MaxPool Mean Min Mish Mod Mul Neg Not Or Pad Pow
    PRelu Range Reciprocal ReduceL1 ReduceL2 ReduceLogSumExp ReduceMax ReduceMean ReduceMin ReduceProd ReduceSum
    ReduceSumSquare Relu Reshape Resize Round Selu Shape Sigmoid Sign Sin Size Slice Softmax Softplus Softsign
    SpaceToDepth Split Sqrt Squeeze Sub Sum Tan Tanh Tile Transpose Trilu Unsqueeze Where Xor
""".split())
"""The default-domain operators an encoder may use: arithmetic, convolution, pooling, normalisation,
activations, attention's matrix products and shape manipulation (what ResNets and ViTs export to).
Left out: random generators (features must be the same on every call), control flow (If, Loop,
Scan), sequence, map, optional and string operators, and anything else no image encoder needs;
each left-out operator is attack surface of the runtime that no encoder pays for."""
INSTALL = "pip install 'crl-bench[onnx]'"
MEMORY_CAP_BYTES = 2 * 2**30
"""Most memory onnxruntime may hold for the ONNX encoders of one process, weights and activations
together: the ``max_mem`` of the CPU arena every session uses (registered once per process,
:func:`_capped_arena`). A ResNet50 at 64 px grows a process by ~350 MiB (its session and a batch of
:data:`MAX_BATCH` frames, peak resident memory on a 2-core AMD EPYC)."""
MAX_BATCH = 64
"""Most frames one onnxruntime call encodes: :class:`OnnxEncoder` splits larger batches (the same
features: the check refuses models whose features change with the batch)."""
ARENA_FULL = "Available memory of"
"""How onnxruntime's arena begins the message of an allocation past its ``max_mem``."""
_ARENA: list[bool] = []


class OnnxEncoderError(NamedError, ValueError):
    """An ONNX file that is not a valid encoder; the message names the problem and the fix."""


@dataclass(frozen=True)
class OnnxInfo:
    """What :func:`check_onnx` read from a valid file."""

    path: Path
    sha256: str
    input_size: int
    feature_dim: int
    opset: int
    input_name: str
    output_name: str


def _onnx():
    try:
        import onnx
    except ImportError:
        raise OnnxEncoderError(f"ONNX encoders need the onnx package: {INSTALL}") from None
    return onnx


def _dims(value_info) -> list[int | str | None]:
    t = value_info.type.tensor_type
    if not t.HasField("shape"):
        return []
    return [d.dim_value if d.HasField("dim_value") else (d.dim_param or None) for d in t.shape.dim]


def _external(model) -> list[str]:
    """Names of tensors whose data lives outside the file (initializers, constant attributes)."""
    onnx = _onnx()
    out = [t.name for t in model.graph.initializer if t.data_location == onnx.TensorProto.EXTERNAL]
    for node in model.graph.node:
        for a in node.attribute:
            tensors = list(a.tensors) + ([a.t] if a.HasField("t") else [])
            out += [f"{node.op_type}.{a.name}" for t in tensors if t.data_location == onnx.TensorProto.EXTERNAL]
            if a.HasField("g") or len(a.graphs):
                raise OnnxEncoderError(f"node {node.name or node.op_type} holds a subgraph ({a.name}); control flow "
                                       "is not accepted in an encoder: export it without If/Loop/Scan")
    return out


def read_onnx(path: str | Path) -> bytes:
    """The bytes of an ONNX encoder file (a named error for a missing or oversized one)."""
    path = Path(path)
    if not path.is_file():
        raise OnnxEncoderError(f"{path} is not a file; an ONNX encoder is one .onnx file")
    size = path.stat().st_size
    if size > MAX_BYTES:
        raise OnnxEncoderError(f"{path} is {size / 2**20:.0f} MiB, over the {MAX_BYTES // 2**20} MiB limit")
    return path.read_bytes()


def check_onnx(path: str | Path, input_size: int | None = None, blob: bytes | None = None) -> OnnxInfo:
    """Check an ONNX encoder file against the contract (module docstring) without running it
    (``input_size``: the side it must take; None: the one its input declares; ``blob``: the file's
    bytes where the caller has read them, :func:`read_onnx`)."""
    path = Path(path)
    blob = read_onnx(path) if blob is None else blob
    onnx = _onnx()
    try:
        model = onnx.load_model_from_string(blob)  # parses the protobuf only: no external data is read
    except Exception as e:  # noqa: BLE001  (protobuf raises its own DecodeError)
        raise OnnxEncoderError(f"{path} is not an ONNX model ({type(e).__name__}: {e}); export it with "
                               "torch.onnx.export or your framework's ONNX exporter") from None
    external = _external(model)
    if external:
        raise OnnxEncoderError(f"{path} keeps {len(external)} tensor(s) outside the file ({', '.join(external[:3])}); "
                               "external data is refused: save with onnx.save_model(model, path, "
                               "save_as_external_data=False)")
    if len(model.functions):
        raise OnnxEncoderError(f"{path} defines model-local functions ({model.functions[0].name}); export with "
                               "them inlined (onnx.inliner.inline_local_functions)")
    domains = sorted({n.domain for n in model.graph.node} - set(DEFAULT_DOMAINS))
    if domains:
        raise OnnxEncoderError(f"{path} uses operators outside the default ONNX domain ({', '.join(domains)}); "
                               "only standard ONNX operators run here: export without custom or contrib ops")
    others = sorted({n.op_type for n in model.graph.node} - ALLOWED_OPS)
    if others:
        raise OnnxEncoderError(f"{path} uses operators an encoder does not need ({', '.join(others)}); the accepted "
                               "ones are crl_bench.models.onnx_encoder.ALLOWED_OPS (no random, control-flow, "
                               "sequence or string operators): export the model without them")
    opsets = {o.domain: o.version for o in model.opset_import}
    opset = next((opsets[d] for d in DEFAULT_DOMAINS if d in opsets), None)
    if opset is None or not OPSETS[0] <= opset <= OPSETS[1]:
        raise OnnxEncoderError(f"{path} has opset {opset}; accepted: {OPSETS[0]}-{OPSETS[1]} (export with "
                               f"opset_version={OPSETS[1]})")
    weights = {t.name for t in model.graph.initializer}
    inputs = [i for i in model.graph.input if i.name not in weights]
    if len(inputs) != 1 or len(model.graph.output) != 1:
        raise OnnxEncoderError(f"{path} has {len(inputs)} input(s) and {len(model.graph.output)} output(s); an "
                               "encoder has one image input and one feature output")
    inp, out = inputs[0], model.graph.output[0]
    floats = onnx.TensorProto.FLOAT
    shape = _dims(inp)
    if input_size is None and len(shape) == 4 and isinstance(shape[2], int) and shape[2] == shape[3]:
        input_size = shape[2]
    if inp.type.tensor_type.elem_type != floats or len(shape) != 4 or shape[1:] != [3, input_size, input_size]:
        raise OnnxEncoderError(f"{path}: input {inp.name!r} is {_describe(inp, onnx)}; it must be float32 "
                               f"(B, 3, {input_size}, {input_size}), RGB in [0, 1], the suite's image size")
    if isinstance(shape[0], int):
        raise OnnxEncoderError(f"{path}: input {inp.name!r} fixes the batch at {shape[0]}; export with a dynamic "
                               "batch dimension (torch.onnx.export(..., dynamic_axes={'x': {0: 'B'}}))")
    oshape = _dims(out)
    if out.type.tensor_type.elem_type != floats or len(oshape) != 2 or not isinstance(oshape[1], int) \
            or oshape[1] < 1:
        raise OnnxEncoderError(f"{path}: output {out.name!r} is {_describe(out, onnx)}; it must be float32 (B, D) "
                               "with a fixed feature size D")
    return OnnxInfo(path, hashlib.sha256(blob).hexdigest(), input_size, int(oshape[1]), int(opset),
                    inp.name, out.name)


def _capped_arena(ort) -> None:
    """Register, once per process, the CPU arena of at most :data:`MEMORY_CAP_BYTES` that every
    :class:`OnnxEncoder` session allocates from (onnxruntime's environment allocators)."""
    if _ARENA:
        return
    where = ort.OrtMemoryInfo("Cpu", ort.OrtAllocatorType.ORT_ARENA_ALLOCATOR, 0, ort.OrtMemType.DEFAULT)
    # arena_extend_strategy 1: grow by what is asked (not to the next power of two), so the cap is the cap
    ort.create_and_register_allocator(where, ort.OrtArenaCfg({"max_mem": MEMORY_CAP_BYTES,
                                                              "arena_extend_strategy": 1}))
    _ARENA.append(True)


def export_onnx(encoder: nn.Module, path: str | Path, input_size: int, opset: int = 17) -> Path:
    """Write a torch encoder (float ``(B, 3, S, S)`` in ``[0, 1]`` -> ``(B, D)``) as an ONNX encoder
    file that :func:`check_onnx` accepts: one file, a dynamic batch, ``opset``. The way to enter the
    leaderboard with an architecture of your own (torch's TorchScript-based exporter)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    example = torch.rand(2, 3, input_size, input_size, generator=torch.Generator().manual_seed(0))
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the tracer's notes on the input checks it freezes
        torch.onnx.export(encoder.eval(), (example,), str(path), input_names=["image"], output_names=["features"],
                          dynamic_axes={"image": {0: "batch"}, "features": {0: "batch"}}, opset_version=opset,
                          dynamo=False)
    check_onnx(path, input_size)
    return path


def _describe(value_info, onnx) -> str:
    elem = onnx.TensorProto.DataType.Name(value_info.type.tensor_type.elem_type)
    return f"{elem} {tuple(_dims(value_info))}"


class OnnxEncoder(nn.Module):
    """A checked ONNX encoder run by onnxruntime on the CPU (frozen: no parameters, no gradients).

    ``forward`` takes float ``(B, 3, S, S)`` in ``[0, 1]`` (or uint8, divided by 255) and returns
    float32 ``(B, D)``."""

    architecture = "onnx"
    strict_size = True

    def __init__(self, path: str | Path, input_size: int | None = None, threads: int = 1):
        super().__init__()
        blob = read_onnx(path)
        self.info = check_onnx(path, input_size, blob)
        try:
            import onnxruntime as ort
        except ImportError:
            raise OnnxEncoderError(f"ONNX encoders need onnxruntime: {INSTALL}") from None
        _capped_arena(ort)
        opts = ort.SessionOptions()
        opts.intra_op_num_threads = opts.inter_op_num_threads = int(threads)
        opts.add_session_config_entry("session.use_env_allocators", "1")  # the capped arena
        # the model's bytes, not its path: nothing is read beside the file
        self.session = self._capped("its weights", ort.InferenceSession, blob, sess_options=opts,
                                    providers=["CPUExecutionProvider"])
        self.in_size, self.feature_dim = self.info.input_size, self.info.feature_dim

    def manifest(self) -> dict:
        """The fields of an encoder manifest the harness reads."""
        return {"architecture": self.architecture, "input_size": self.in_size, "feature_dim": self.feature_dim,
                "method": "submission", "encoder_sha256": self.info.sha256, "onnx_opset": self.info.opset}

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if x.dtype == torch.uint8:
            x = x.float() / 255.0
        if x.ndim != 4 or tuple(x.shape[1:]) != (3, self.in_size, self.in_size):
            raise ValueError(f"{self.info.path.name} expects (B, 3, {self.in_size}, {self.in_size}); got "
                             f"{tuple(x.shape)}")
        arr = np.ascontiguousarray(x.detach().to("cpu", torch.float32).numpy())
        outs = [np.zeros((0, self.feature_dim), np.float32)]
        for s in range(0, len(arr), MAX_BATCH):
            chunk = arr[s:s + MAX_BATCH]
            (out,) = self._capped(f"a batch of {len(chunk)} frames", self.session.run, [self.info.output_name],
                                  {self.info.input_name: chunk})
            if out.shape != (len(chunk), self.feature_dim):
                raise OnnxEncoderError(f"{self.info.path}: output shape {out.shape} for a batch of {len(chunk)}; "
                                       f"expected ({len(chunk)}, {self.feature_dim})")
            outs.append(np.asarray(out, dtype=np.float32))
        return torch.from_numpy(np.concatenate(outs)).to(x.device)

    def _capped(self, what: str, call, *args, **kwargs):
        """``call(*args, **kwargs)``, with onnxruntime's arena-full failure as an
        :class:`OnnxEncoderError` naming the cap and ``what`` needed it."""
        try:
            return call(*args, **kwargs)
        except Exception as e:  # noqa: BLE001  (onnxruntime raises its own exception types)
            if ARENA_FULL not in str(e):
                raise
            raise OnnxEncoderError(f"{self.info.path} needs more than the {MEMORY_CAP_BYTES / 2**30:g} GiB onnxruntime "
                                   f"may hold (crl_bench.models.onnx_encoder.MEMORY_CAP_BYTES) for {what} at "
                                   f"{self.info.input_size} px; "
                                   "submit a smaller model") from None

    def __getstate__(self):  # an inference session is not picklable; nothing should need to pickle one
        raise TypeError("OnnxEncoder is not picklable; load it in each process from its file")
