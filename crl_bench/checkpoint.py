"""Checkpoints: the one encoder format, trainer state files, atomic writes. No pickle anywhere.

Encoder checkpoint (what every method produces and the leaderboard accepts) is a
directory holding

* ``encoder.safetensors`` - the encoder's ``state_dict`` (normalisation buffers included);
* ``manifest.json`` - ``architecture`` (a :data:`crl_bench.models.encoders.ENCODERS` name),
  ``input_size``, ``normalization`` (``{"mean": [3 floats], "std": [3 floats]}``),
  ``feature_dim``, ``method``, ``config`` (dict), ``frames_seen``, ``code_version``,
  ``format_version``, ``encoder_sha256`` (of the tensor file, ties the pair together) and any
  extra fields the caller adds (e.g. ``authors``).

:func:`load_encoder` validates everything and raises :class:`CheckpointError` with a message
naming the problem (missing file, field, tensor, shape, non-finite values).

Trainer state (:func:`save_state` / :func:`load_state`) is one safetensors file holding a nested
structure of dicts/lists/tuples with tensors and JSON scalars (e.g. ``{"policy":
model.state_dict(), "optim": optimizer.state_dict(), "step": 1000}``): tensors are stored under
path-like keys, the rest of the structure (with typed dict keys, so the integer parameter ids of
an optimiser state survive) is JSON in the safetensors header metadata.

All files are written atomically (:func:`crl_bench.files.atomic_write_bytes`: temp file in the same
directory, fsync, ``os.replace``); a failed write raises :class:`CheckpointWriteError` and keeps the
previous file. Tensor files are byte-stable: one seed, one file (:func:`crl_bench.files.stable_safetensors`).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import os
from pathlib import Path
from typing import Any

import numpy as np
import torch
from safetensors.torch import load as st_load
from safetensors.torch import save as st_save

from crl_bench.files import CheckpointWriteError, RunFileError, atomic_write_bytes, stable_safetensors
from crl_bench.models.encoders import ENCODERS, Encoder, make_encoder

__all__ = [
    "CheckpointError",
    "CheckpointWriteError",
    "ENCODER_FILE",
    "FORMAT_VERSION",
    "MANIFEST_FILE",
    "REQUIRED_MANIFEST_FIELDS",
    "atomic_write_bytes",
    "load_encoder",
    "load_state",
    "save_encoder",
    "save_state",
]

FORMAT_VERSION = 1
ENCODER_FILE = "encoder.safetensors"
MANIFEST_FILE = "manifest.json"
REQUIRED_MANIFEST_FIELDS = (
    "architecture",
    "input_size",
    "normalization",
    "feature_dim",
    "method",
    "config",
    "frames_seen",
    "code_version",
    "format_version",
)
_STATE_KEY = "crl_bench.structure"
_META_KEY = "crl_bench.meta"


class CheckpointError(RunFileError):
    """A checkpoint is missing, corrupt or does not match its declared architecture (a ``ValueError``)."""


def _code_version() -> str:
    try:
        import crl_bench

        return str(getattr(crl_bench, "__version__", "0.1.0"))
    except Exception:  # pragma: no cover - crl_bench is importable whenever this module is
        return "0.1.0"


def _json_default(obj: Any) -> Any:
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return dataclasses.asdict(obj)
    if isinstance(obj, Path):
        return str(obj)
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, (set, frozenset)):
        return sorted(obj)
    if isinstance(obj, torch.Tensor) and obj.numel() == 1:
        return obj.item()
    raise TypeError(f"not JSON serialisable: {type(obj).__name__}")


def _cpu_tensor(t: torch.Tensor) -> torch.Tensor:
    # clone: safetensors refuses tensors that share storage (tied weights, views).
    return t.detach().to("cpu").contiguous().clone()


# --------------------------------------------------------------------------- encoder checkpoints


def save_encoder(path_dir: str | os.PathLike, encoder: Encoder, manifest: dict) -> dict:
    """Save ``encoder`` as ``path_dir/encoder.safetensors`` + ``path_dir/manifest.json``.

    ``manifest`` must give ``method``; ``config`` (default ``{}``), ``frames_seen`` (default 0)
    and any extra fields are kept. ``architecture``, ``input_size``, ``normalization``,
    ``feature_dim``, ``code_version``, ``format_version`` and ``encoder_sha256`` are filled in
    from the encoder; if the caller gives one of the first four it must agree with the encoder.
    The tensor file is written before the manifest, each atomically. Returns the manifest written.

    Raises:
        ValueError: ``method`` missing, encoder not built by ``make_encoder``, disagreeing fields,
            or a manifest that is not JSON serialisable.
    """
    arch = getattr(encoder, "architecture", "")
    if arch not in ENCODERS:
        raise ValueError(
            f"encoder.architecture {arch!r} is not a registered encoder ({', '.join(sorted(ENCODERS))}); "
            "build encoders with crl_bench.models.encoders.make_encoder"
        )
    if "method" not in manifest:
        raise ValueError("manifest must give 'method' (the pretraining method that produced the encoder)")
    derived = {
        "architecture": arch,
        "input_size": int(encoder.in_size),
        "normalization": {
            "mean": [float(v) for v in encoder.mean.flatten()],
            "std": [float(v) for v in encoder.std.flatten()],
        },
        "feature_dim": int(encoder.feature_dim),
    }
    for key, value in derived.items():
        if key in manifest and json.loads(json.dumps(manifest[key], default=_json_default)) != value:
            raise ValueError(
                f"manifest field {key!r} = {manifest[key]!r} disagrees with the encoder ({value!r})"
            )
    tensors = {k: _cpu_tensor(v) for k, v in encoder.state_dict().items()}
    blob = stable_safetensors(st_save(tensors, metadata={"format": "pt", "architecture": arch}))
    out = {"config": {}, "frames_seen": 0, **manifest, **derived}
    out["frames_seen"] = int(out["frames_seen"])
    out["code_version"] = manifest.get("code_version", _code_version())
    out["format_version"] = FORMAT_VERSION
    out["encoder_sha256"] = hashlib.sha256(blob).hexdigest()
    try:
        text = json.dumps(out, indent=2, sort_keys=True, default=_json_default, allow_nan=False)
    except (TypeError, ValueError) as e:
        raise ValueError(f"manifest is not JSON serialisable: {e}") from e
    path_dir = Path(path_dir)
    path_dir.mkdir(parents=True, exist_ok=True)
    atomic_write_bytes(path_dir / ENCODER_FILE, blob)
    atomic_write_bytes(path_dir / MANIFEST_FILE, (text + "\n").encode())
    return json.loads(text)


def _check_manifest(manifest: Any, mpath: Path) -> None:
    if not isinstance(manifest, dict):
        raise CheckpointError(f"{mpath}: manifest must be a JSON object, got {type(manifest).__name__}")
    for field in REQUIRED_MANIFEST_FIELDS:
        if field not in manifest:
            raise CheckpointError(f"{mpath}: missing manifest field {field!r}")

    def bad(field: str, why: str) -> CheckpointError:
        return CheckpointError(f"{mpath}: manifest field {field!r} {why}; got {manifest[field]!r}")

    def is_int(v: Any) -> bool:
        return isinstance(v, int) and not isinstance(v, bool)

    if not isinstance(manifest["architecture"], str):
        raise bad("architecture", "must be a string")
    if manifest["architecture"] not in ENCODERS:
        raise CheckpointError(
            f"{mpath}: unknown architecture {manifest['architecture']!r}; "
            f"valid encoders: {', '.join(sorted(ENCODERS))}"
        )
    for field in ("input_size", "feature_dim", "frames_seen", "format_version"):
        if not is_int(manifest[field]) or manifest[field] < 0:
            raise bad(field, "must be a non-negative integer")
    if manifest["format_version"] > FORMAT_VERSION:
        raise bad("format_version", f"is newer than this code understands ({FORMAT_VERSION})")
    norm = manifest["normalization"]
    if not isinstance(norm, dict):
        raise bad("normalization", "must be an object with 'mean' and 'std'")
    for key in ("mean", "std"):
        vals = norm.get(key)
        ok = isinstance(vals, list) and len(vals) == 3
        ok = ok and all(
            isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in vals
        )
        if not ok or (key == "std" and min(vals) <= 0):
            raise CheckpointError(
                f"{mpath}: manifest field 'normalization.{key}' must be 3 finite numbers; got {vals!r}"
            )
    if not isinstance(manifest["method"], str):
        raise bad("method", "must be a string")
    if not isinstance(manifest["config"], dict):
        raise bad("config", "must be an object")


def load_encoder(path_dir: str | os.PathLike, device: str | torch.device = "cpu") -> tuple[Encoder, dict]:
    """Load and validate an encoder checkpoint directory (or an ONNX encoder file,
    :mod:`crl_bench.models.onnx_encoder`); returns ``(encoder in eval mode, manifest)``.

    Raises:
        CheckpointError: missing file; manifest not JSON, missing a field or with a bad value;
            unknown architecture; corrupt safetensors; a tensor missing, unexpected, of the wrong
            shape or dtype; non-finite values; a hash or normalisation that disagrees with the
            manifest. The message names the file and the first problem found.
    """
    path_dir = Path(path_dir)
    if path_dir.suffix == ".onnx" and path_dir.is_file():  # an encoder of any architecture (models/onnx_encoder.py)
        from crl_bench.models.onnx_encoder import OnnxEncoder, OnnxEncoderError

        try:
            encoder = OnnxEncoder(path_dir)
        except OnnxEncoderError as e:
            raise CheckpointError(str(e)) from None
        return encoder.eval(), encoder.manifest()
    mpath, tpath = path_dir / MANIFEST_FILE, path_dir / ENCODER_FILE
    for p in (mpath, tpath):
        if not p.is_file():
            raise CheckpointError(f"missing checkpoint file {p.name} in {path_dir}")
    try:
        manifest = json.loads(mpath.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as e:
        raise CheckpointError(f"{mpath}: manifest is not valid JSON ({e})") from e
    _check_manifest(manifest, mpath)

    blob = tpath.read_bytes()
    try:
        tensors = st_load(blob)
    except Exception as e:
        raise CheckpointError(f"{tpath}: corrupt safetensors file ({type(e).__name__}: {e})") from e
    sha = manifest.get("encoder_sha256")
    if sha is not None and hashlib.sha256(blob).hexdigest() != sha:
        raise CheckpointError(
            f"{tpath}: corrupt or replaced tensor file "
            "(its sha256 differs from the manifest's encoder_sha256)"
        )

    arch = manifest["architecture"]
    try:
        encoder = make_encoder(arch, manifest["input_size"])
    except ValueError as e:
        raise CheckpointError(f"{mpath}: manifest field 'input_size' unusable for {arch}: {e}") from e
    if manifest["feature_dim"] != encoder.feature_dim:
        raise CheckpointError(
            f"{mpath}: manifest field 'feature_dim' = {manifest['feature_dim']} "
            f"but {arch} gives {encoder.feature_dim}"
        )

    expected = encoder.state_dict()
    for name, ref in expected.items():
        if name not in tensors:
            raise CheckpointError(f"{tpath}: missing tensor {name!r} for architecture {arch}")
        got = tensors[name]
        if tuple(got.shape) != tuple(ref.shape):
            raise CheckpointError(
                f"{tpath}: tensor {name!r} has shape {tuple(got.shape)}, {arch} expects {tuple(ref.shape)}"
            )
        if got.is_floating_point() != ref.is_floating_point() or (
            not ref.is_floating_point() and got.dtype != ref.dtype
        ):
            raise CheckpointError(
                f"{tpath}: tensor {name!r} has dtype {got.dtype}, {arch} expects {ref.dtype}"
            )
        if got.is_floating_point() and not bool(torch.isfinite(got).all()):
            raise CheckpointError(f"{tpath}: tensor {name!r} has non-finite values (NaN or inf)")
    extra = sorted(set(tensors) - set(expected))
    if extra:
        raise CheckpointError(f"{tpath}: unexpected tensor {extra[0]!r} for architecture {arch}")

    norm = manifest["normalization"]
    for key in ("mean", "std"):
        stored = tensors[key].flatten().double()
        if not torch.allclose(stored, torch.tensor(norm[key], dtype=torch.float64), atol=1e-6):
            raise CheckpointError(
                f"{mpath}: manifest field 'normalization.{key}' = {norm[key]} disagrees with the "
                f"encoder's {key} buffer {stored.tolist()}"
            )

    encoder.load_state_dict({k: v.to(expected[k].dtype) for k, v in tensors.items()}, strict=True)
    return encoder.to(device).eval(), manifest


# --------------------------------------------------------------------------- trainer state


def _flatten(obj: Any, prefix: str, tensors: dict[str, torch.Tensor]) -> Any:
    """JSON skeleton of ``obj``; tensors and arrays are moved into ``tensors`` under unique keys."""
    if isinstance(obj, (torch.Tensor, np.ndarray)):
        key = prefix or "tensor"
        i = 1
        while key in tensors:
            key, i = f"{prefix}#{i}", i + 1
        if isinstance(obj, np.ndarray):
            tensors[key] = torch.from_numpy(np.ascontiguousarray(obj)).clone()
            return {"__ndarray__": key}
        tensors[key] = _cpu_tensor(obj)
        return {"__tensor__": key}
    if isinstance(obj, dict):
        items = []
        for k, v in obj.items():
            if not (k is None or isinstance(k, (str, int, float, bool))):
                raise ValueError(f"save_state: unsupported dict key type {type(k).__name__} at {prefix!r}")
            items.append([k, _flatten(v, f"{prefix}/{k}" if prefix else str(k), tensors)])
        return {"__dict__": items}
    if isinstance(obj, (list, tuple)):
        out = [_flatten(v, f"{prefix}/{i}" if prefix else str(i), tensors) for i, v in enumerate(obj)]
        return {"__tuple__": out} if isinstance(obj, tuple) else out
    if isinstance(obj, np.generic):
        return obj.item()
    if obj is None or isinstance(obj, (str, int, float, bool)):
        return obj
    raise ValueError(f"save_state: unsupported value of type {type(obj).__name__} at {prefix!r}")


def _unflatten(skel: Any, tensors: dict[str, torch.Tensor]) -> Any:
    if isinstance(skel, dict):
        if "__tensor__" in skel:
            return tensors[skel["__tensor__"]]
        if "__ndarray__" in skel:
            return tensors[skel["__ndarray__"]].numpy()
        if "__tuple__" in skel:
            return tuple(_unflatten(v, tensors) for v in skel["__tuple__"])
        if "__dict__" in skel:
            return {k: _unflatten(v, tensors) for k, v in skel["__dict__"]}
        raise ValueError(f"unknown node {sorted(skel)}")
    if isinstance(skel, list):
        return [_unflatten(v, tensors) for v in skel]
    return skel


def save_state(path: str | os.PathLike, tensors: dict[str, Any], meta: dict | None = None) -> None:
    """Atomically save a nested state (e.g. model and optimiser ``state_dict``s) to one safetensors file.

    Args:
        path: destination file (conventionally ``*.safetensors``).
        tensors: a dict whose values may be tensors, numpy arrays, JSON scalars, or nested
            dicts/lists/tuples of those (``torch.optim.Optimizer.state_dict()`` included). Dict keys
            may be str/int/float/bool/None and keep their type on load.
        meta: JSON-serialisable metadata (step counts, config, ...), returned by :func:`load_state`.

    Raises:
        ValueError: a value or key of an unsupported type, or ``meta`` not JSON serialisable.
    """
    if not isinstance(tensors, dict):
        raise ValueError(f"save_state expects a dict, got {type(tensors).__name__}")
    flat: dict[str, torch.Tensor] = {}
    skeleton = _flatten(tensors, "", flat)
    try:
        metadata = {
            _STATE_KEY: json.dumps(skeleton),
            _META_KEY: json.dumps(meta or {}, default=_json_default),
            "format_version": str(FORMAT_VERSION),
        }
    except (TypeError, ValueError) as e:
        raise ValueError(f"save_state: meta is not JSON serialisable: {e}") from e
    atomic_write_bytes(path, stable_safetensors(st_save(flat, metadata=metadata)))


def load_state(path: str | os.PathLike) -> tuple[dict[str, Any], dict]:
    """Load a file written by :func:`save_state`; returns ``(state, meta)`` with tensors on CPU.

    Raises:
        CheckpointError: missing file, corrupt safetensors, or metadata that is not a
            :func:`save_state` structure.
    """
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"missing state file {path}")
    blob = path.read_bytes()
    try:
        flat = st_load(blob)
        header_len = int.from_bytes(blob[:8], "little")
        header = json.loads(blob[8 : 8 + header_len])
    except Exception as e:
        raise CheckpointError(f"{path}: corrupt safetensors file ({type(e).__name__}: {e})") from e
    metadata = header.get("__metadata__") or {}
    if _STATE_KEY not in metadata:
        raise CheckpointError(
            f"{path}: not a crl_bench state file (no {_STATE_KEY!r} in the header metadata)"
        )
    try:
        state = _unflatten(json.loads(metadata[_STATE_KEY]), flat)
        meta = json.loads(metadata.get(_META_KEY, "{}"))
    except (json.JSONDecodeError, KeyError, ValueError, TypeError) as e:
        raise CheckpointError(f"{path}: corrupt state structure in the header metadata ({e})") from e
    return state, meta
