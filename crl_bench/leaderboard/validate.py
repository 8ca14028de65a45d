"""Checks of a submission, before any evaluation: each failure a :class:`SubmissionError` naming the
problem and the fix. Only weights are read (safetensors, never pickle) or an ONNX graph of standard
operators run by onnxruntime; no submitted code runs."""

from __future__ import annotations

import hashlib
import time
from dataclasses import dataclass
from pathlib import Path

import torch

from crl_bench.checkpoint import ENCODER_FILE, MANIFEST_FILE, CheckpointError, load_encoder

MAX_BYTES = 512 * 2**20
"""Largest ``encoder.safetensors`` accepted (a ResNet50 is ~100 MB)."""
FRAME_BUDGET_S = 0.025
"""Most seconds an ONNX encoder may take per frame at the suite's size on one CPU thread, timed when
it is checked, on the machine that checks it: a ResNet50 at 64 px takes 9-13 ms on a 2-core AMD
EPYC; at the budget, encoding a ``small`` submission's ~150k frames alone takes about an hour."""
BUDGET_FRAMES = 16
"""Frames of the check's timed batch."""
BUDGET_RUNS = 3
"""Timed runs of that batch; the fastest is compared with the budget."""
BATCH_CHECK_FRAMES = 4
"""Frames of that batch encoded again one at a time, to compare."""
BATCH_RTOL = 1e-3
"""How far (a share of the largest feature) a frame's features may move between a batch of one and
a batch of :data:`BUDGET_FRAMES`: float rounding of batched kernels moves it by 0 to ~1e-6 (0 for
every registered encoder exported and run by onnxruntime on a 2-core AMD EPYC), batch statistics
(a BatchNorm exported in training mode) move it by ~1."""
MAX_MANIFEST_BYTES = 2**20
"""Largest ``manifest.json`` accepted."""
PICKLE_MAGIC = (b"\x80\x02", b"\x80\x03", b"\x80\x04", b"\x80\x05", b"PK\x03\x04")
"""Leading bytes of pickles and of torch's zip checkpoints (a ``.pth`` renamed ``.safetensors``)."""


class SubmissionError(ValueError):
    """A submission that cannot be evaluated; the message names the problem and the fix."""


@dataclass(frozen=True)
class Submission:
    """A validated submission: where it is, its weights' sha256 and its manifest."""

    path: Path
    sha256: str
    architecture: str
    input_size: int
    manifest: dict


def check(path: str | Path, input_sizes: tuple[int, ...] | None = None) -> Submission:
    """Validate an encoder directory (``encoder.safetensors`` + ``manifest.json`` of a registered
    architecture) or an ONNX encoder file of any architecture (:func:`check_onnx_submission`); with
    ``input_sizes``, its input size must be one of them (what the suite renders)."""
    path = Path(path)
    if path.suffix == ".onnx":
        return check_onnx_submission(path, input_sizes)
    if not path.is_dir():
        raise SubmissionError(f"{path} is not a directory; submit the directory holding {ENCODER_FILE} and "
                              f"{MANIFEST_FILE} (crl_bench.checkpoint.save_encoder writes it), or one .onnx file")
    weights, manifest = path / ENCODER_FILE, path / MANIFEST_FILE
    for f in (weights, manifest):
        if not f.is_file():
            raise SubmissionError(f"{path} has no {f.name}; a submission is {ENCODER_FILE} + {MANIFEST_FILE}")
    size = weights.stat().st_size
    if size > MAX_BYTES:
        raise SubmissionError(f"{weights} is {size / 2**20:.0f} MiB, over the {MAX_BYTES // 2**20} MiB limit")
    if manifest.stat().st_size > MAX_MANIFEST_BYTES:
        raise SubmissionError(f"{manifest} is over {MAX_MANIFEST_BYTES // 1024} KiB; a manifest is a small JSON file")
    with open(weights, "rb") as f:
        head = f.read(8)
    if head.startswith(PICKLE_MAGIC):
        raise SubmissionError(f"{weights} is a pickle or torch zip checkpoint, not safetensors; pickles are never "
                              "loaded: convert with safetensors.torch.save_file(state_dict, ...)")
    try:
        _, meta = load_encoder(path)
    except CheckpointError as e:
        raise SubmissionError(f"invalid submission: {e}") from None
    if input_sizes is not None and int(meta["input_size"]) not in input_sizes:
        raise SubmissionError(f"{manifest}: input_size {meta['input_size']} is not one the suite renders "
                              f"({', '.join(map(str, input_sizes))}); train or export the encoder at that size")
    sha = hashlib.sha256(weights.read_bytes()).hexdigest()
    return Submission(path, sha, str(meta["architecture"]), int(meta["input_size"]), meta)


def check_onnx_submission(path: Path, input_sizes: tuple[int, ...] | None = None,
                          frame_budget_s: float = FRAME_BUDGET_S) -> Submission:
    """Validate an ONNX encoder file (:func:`crl_bench.models.onnx_encoder.check_onnx`: one file, no
    external data, default-domain operators of the allow-list, an accepted opset, ``(B, 3, S, S)``
    in, ``(B, D)`` out), then run it: within onnxruntime's memory cap at the largest batch it will
    ever see (:data:`~crl_bench.models.onnx_encoder.MAX_BATCH` frames,
    :data:`~crl_bench.models.onnx_encoder.MEMORY_CAP_BYTES`); on a batch of :data:`BUDGET_FRAMES`
    frames (noise, black, grey, white), finite features of the declared size, at most
    ``frame_budget_s`` a frame, and the features of a frame alone those it has in the batch (within
    :data:`BATCH_RTOL`)."""
    from crl_bench.models.onnx_encoder import MAX_BATCH, OnnxEncoder, OnnxEncoderError

    def runtime(fn, *args):
        try:
            return fn(*args)
        except OnnxEncoderError as e:
            raise SubmissionError(f"invalid submission: {e}") from None
        except Exception as e:  # noqa: BLE001  (onnxruntime's own errors: a graph it cannot load or run)
            raise SubmissionError(f"invalid submission: onnxruntime cannot run {path} ({type(e).__name__}: {e}); "
                                  "check the export with onnx.checker.check_model and onnxruntime") from None

    encoder = runtime(OnnxEncoder, path)  # the contract checked (the file parsed once) before the runtime sees it
    info = encoder.info
    if input_sizes is not None and info.input_size not in input_sizes:
        raise SubmissionError(f"{path}: input size {info.input_size} is not one the suite renders "
                              f"({', '.join(map(str, input_sizes))}); export the encoder at that size")
    size = info.input_size
    noise = torch.rand(BUDGET_FRAMES - 3, 3, size, size, generator=torch.Generator().manual_seed(0))
    flat = torch.tensor([0.0, 0.5, 1.0])[:, None, None, None].expand(3, 3, size, size)  # black, grey, white
    frames = torch.cat([noise, flat])
    # the memory the largest batch needs (over the cap: a named refusal); also the warm-up, as the
    # runtime's first call allocates its buffers
    runtime(encoder, frames.repeat((MAX_BATCH + len(frames) - 1) // len(frames), 1, 1, 1)[:MAX_BATCH])
    per_frame = float("inf")
    for _ in range(BUDGET_RUNS):  # the fastest run: a busy machine slows some runs, not the model
        t0 = time.perf_counter()
        feats = runtime(encoder, frames)
        per_frame = min(per_frame, (time.perf_counter() - t0) / len(frames))
    if not torch.isfinite(feats).all():
        raise SubmissionError(f"invalid submission: {path} gives non-finite features on images in [0, 1] (noise, "
                              "black, grey or white frames); make the model finite on every image")
    if per_frame > frame_budget_s:
        raise SubmissionError(f"invalid submission: {path} takes {per_frame * 1e3:.1f} ms a frame at {size} px on one "
                              f"CPU thread, over the {frame_budget_s * 1e3:.0f} ms budget "
                              "(crl_bench.leaderboard.validate.FRAME_BUDGET_S); submit a smaller model")
    alone = torch.cat([runtime(encoder, frames[i:i + 1]) for i in range(BATCH_CHECK_FRAMES)])
    scale = float(feats.abs().max()) or 1.0
    worst = float((alone - feats[:BATCH_CHECK_FRAMES]).abs().max())
    if worst > BATCH_RTOL * scale:
        raise SubmissionError(f"invalid submission: {path}'s features of a frame change with the batch it is in "
                              f"(by {worst:.3g}, {worst / scale:.1%} of the largest feature); export the model in "
                              "inference mode (model.eval(): no batch statistics)")
    return Submission(path, info.sha256, "onnx", info.input_size, encoder.manifest())
