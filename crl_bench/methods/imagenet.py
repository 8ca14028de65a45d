"""``imagenet``: torchvision ImageNet weights from a local file the user names (no download).

The file is torchvision's ResNet-50 ``state_dict`` (e.g. ``resnet50-11ad3fa6.pth`` from
``torchvision.models.ResNet50_Weights.IMAGENET1K_V2``), as ``.pth`` (read with
``torch.load(weights_only=True)``, which refuses arbitrary pickled objects) or ``.safetensors``.
It loads into the ``resnet50`` encoder (torchvision's BatchNorm layout; ``fc`` is dropped).
"""

from __future__ import annotations

from pathlib import Path

import torch

from crl_bench.methods.base import Method, register_method
from crl_bench.models.encoders import Encoder, make_encoder


def load_imagenet_encoder(path: str | Path, image_size: int) -> Encoder:
    """A ``resnet50`` encoder with torchvision ImageNet weights read from ``path``."""
    path = Path(path) if path else None
    if path is None or not path.is_file():
        raise FileNotFoundError(
            f"ImageNet weights file not found: {path}. Nothing is downloaded at run time: fetch torchvision's "
            "ResNet-50 weights (ResNet50_Weights.IMAGENET1K_V2, resnet50-11ad3fa6.pth) on a machine with "
            "internet access and pass its path with --weights PATH")
    if path.suffix == ".safetensors":
        from safetensors.torch import load_file

        state = load_file(str(path))
    else:
        try:
            state = torch.load(path, map_location="cpu", weights_only=True)
        except Exception as e:  # not a tensor-only checkpoint
            raise ValueError(f"{path} is not a torchvision state_dict of tensors: {e}") from e
    if not isinstance(state, dict) or "conv1.weight" not in state:
        raise ValueError(f"{path} does not look like a torchvision ResNet-50 state_dict (no conv1.weight)")
    enc = make_encoder("resnet50", image_size)
    state = {f"backbone.{k}": v for k, v in state.items() if not k.startswith("fc.")}
    missing, unexpected = enc.load_state_dict(state, strict=False)
    missing = [k for k in missing if k not in ("mean", "std")]
    if missing or unexpected:
        raise ValueError(f"{path}: weights do not match ResNet-50 (missing {missing[:3]}, unexpected {unexpected[:3]})")
    return enc.eval()


@register_method
class ImageNet(Method):
    """No exploration: the encoder is ImageNet-pretrained ResNet-50 from a local file."""

    name = "imagenet"
    kind = "weights"

    def __init__(self, cfg, device, weights: str | Path | None = None):
        super().__init__(cfg, device)
        self.encoder = load_imagenet_encoder(weights, cfg.image_size).to(device)

    def export_encoder(self):
        return self.encoder
