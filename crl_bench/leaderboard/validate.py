"""Checks of a submission, before any evaluation: each failure a :class:`SubmissionError` naming the
problem and the fix. Only weights are read (safetensors, never pickle); no submitted code runs."""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from pathlib import Path

from crl_bench.checkpoint import ENCODER_FILE, MANIFEST_FILE, CheckpointError, load_encoder

MAX_BYTES = 512 * 2**20
"""Largest ``encoder.safetensors`` accepted (a ResNet50 is ~100 MB)."""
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
    """Validate an encoder directory (``encoder.safetensors`` + ``manifest.json``); with
    ``input_sizes``, its input size must be one of them (what the suite renders)."""
    path = Path(path)
    if not path.is_dir():
        raise SubmissionError(f"{path} is not a directory; submit the directory holding {ENCODER_FILE} and "
                              f"{MANIFEST_FILE} (crl_bench.checkpoint.save_encoder writes it)")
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
