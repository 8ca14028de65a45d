"""LPIPS (Zhang et al., "The Unreasonable Effectiveness of Deep Features as a Perceptual Metric",
CVPR 2018), the VGG variant, from weights the user has on disk (nothing is downloaded).

The distance of two images: VGG16 activations at relu1_2, relu2_2, relu3_3, relu4_3 and relu5_3 of
both (inputs in [-1, 1], shifted and scaled by LPIPS's ``ScalingLayer``), each unit-normalised over
channels, squared differences weighted per channel by the learned non-negative linear layers,
averaged over space and summed over the five layers (the ``lpips`` package's ``LPIPS(net="vgg")``).

Two files: torchvision's VGG16 ImageNet weights (``vgg16-397923af.pth``, keys ``features.*``) and
the LPIPS linear layers (the ``lpips`` package's ``weights/v0.1/vgg.pth``, keys
``lin{0..4}.model.1.weight``), each ``.pth`` (read with ``torch.load(weights_only=True)``, which
refuses pickled code) or ``.safetensors``.
"""

from __future__ import annotations

from pathlib import Path

import torch
from torch import nn

SHIFT = (-0.030, -0.088, -0.188)
SCALE = (0.458, 0.448, 0.450)
"""LPIPS's ``ScalingLayer`` constants (per RGB channel, on inputs in [-1, 1])."""
TAPS = (3, 8, 15, 22, 29)
"""Indices in ``torchvision.models.vgg16().features`` of relu1_2, relu2_2, relu3_3, relu4_3, relu5_3."""
CHANNELS = (64, 128, 256, 512, 512)


def _load(path: Path, what: str) -> dict[str, torch.Tensor]:
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{what} weights not found: {path} (a local file; nothing is downloaded)")
    if path.suffix == ".safetensors":
        from safetensors.torch import load_file

        return load_file(str(path))
    try:
        state = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as e:
        raise ValueError(f"{path} is not a weights file torch.load(weights_only=True) reads ({e})") from None
    if not isinstance(state, dict):
        raise ValueError(f"{path} holds a {type(state).__name__}, not a state dict of {what} weights")
    return state


class LPIPS(nn.Module):
    """LPIPS-VGG distance; ``forward(x, y)``: (N,) distances of float (N, 3, H, W) images in [0, 1]."""

    def __init__(self, vgg_weights: str | Path, lin_weights: str | Path):
        super().__init__()
        from torchvision.models import vgg16

        features = vgg16(weights=None).features[: TAPS[-1] + 1]
        state = {k[len("features."):]: v for k, v in _load(vgg_weights, "VGG16").items() if k.startswith("features.")}
        try:
            features.load_state_dict(state)
        except RuntimeError as e:
            raise ValueError(f"{vgg_weights} does not hold torchvision's VGG16 features ({str(e)[:200]})") from None
        self.features = features.eval().requires_grad_(False)
        lin = _load(lin_weights, "LPIPS linear")
        self.lin = nn.ParameterList()
        for k, c in enumerate(CHANNELS):
            w = lin.get(f"lin{k}.model.1.weight")
            if w is None or tuple(w.shape) != (1, c, 1, 1):
                raise ValueError(f"{lin_weights} has no lin{k}.model.1.weight of shape (1, {c}, 1, 1); "
                                 "give the lpips package's weights/v0.1/vgg.pth")
            self.lin.append(nn.Parameter(w.float(), requires_grad=False))
        self.register_buffer("shift", torch.tensor(SHIFT).view(1, 3, 1, 1))
        self.register_buffer("scale", torch.tensor(SCALE).view(1, 3, 1, 1))

    def _taps(self, x: torch.Tensor) -> list[torch.Tensor]:
        h, out = (2 * x - 1 - self.shift) / self.scale, []
        for i, layer in enumerate(self.features):
            h = layer(h)
            if i in TAPS:
                out.append(h / (h.pow(2).sum(1, keepdim=True).sqrt() + 1e-10))
        return out

    @torch.no_grad()
    def forward(self, x: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
        return sum((w * (a - b).pow(2)).sum(1).mean((1, 2))
                   for w, a, b in zip(self.lin, self._taps(x), self._taps(y)))
