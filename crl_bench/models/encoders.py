"""Visual encoders behind one registry, and the SimCLR projection head (the paper, l. 282: docs/fidelity.md).

Every encoder maps float RGB images ``(B, 3, H, W)`` in ``[0, 1]`` to a ``(B, feature_dim)``
feature. Normalisation happens inside the module with its own ``mean``/``std`` buffers, so a saved
checkpoint (``crl_bench/checkpoint.py``) carries it and consumers never need to know the stats.

Registry names:

* ``resnet50_gn`` - torchvision ResNet50 (random init) with GroupNorm instead of BatchNorm, final
  average pool, 2048-d (paper scale).
* ``resnet18_gn`` - the same with ResNet18, 512-d.
* ``small_cnn`` - a Nature-DQN-style CNN (conv 32-64-64, adaptive average pool to 4x4, linear to
  256-d, ReLU) for 64x64 / 128x128 CPU profiles.

GroupNorm (not BatchNorm) keeps features independent of the batch, which matters for RL rollouts
of a few environments and for frozen-encoder downstream use.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import torch
import torch.nn as nn
import torch.nn.functional as F
import torchvision

__all__ = [
    "ENCODERS",
    "IMAGENET_MEAN",
    "IMAGENET_STD",
    "Encoder",
    "ProjectionHead",
    "SmallCNN",
    "group_norm",
    "make_encoder",
    "ResNetGN",
]

IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)
#: Smallest image side a ResNet accepts (five stride-2 stages leave a 1x1 map at 32).
RESNET_MIN_SIZE = 32
#: Smallest ``in_size`` the small CNN's 8/4/3 convolutions accept.
SMALL_CNN_MIN_SIZE = 36


def group_norm(num_channels: int, max_groups: int = 32) -> nn.GroupNorm:
    """GroupNorm with ``max_groups`` groups, or the largest divisor of ``num_channels`` below it."""
    groups = max(g for g in range(1, min(max_groups, num_channels) + 1) if num_channels % g == 0)
    return nn.GroupNorm(groups, num_channels)


def replace_batchnorm(module: nn.Module, max_groups: int = 32) -> nn.Module:
    """Replace every ``BatchNorm2d`` inside ``module`` (in place) with :func:`group_norm`."""
    for name, child in module.named_children():
        if isinstance(child, nn.BatchNorm2d):
            setattr(module, name, group_norm(child.num_features, max_groups))
        else:
            replace_batchnorm(child, max_groups)
    return module


class Encoder(nn.Module):
    """Base class: input validation and in-module normalisation.

    Subclasses set ``feature_dim`` and implement :meth:`features` on normalised images.

    Attributes:
        architecture: the registry name (set by :func:`make_encoder`).
        in_size: the image side the encoder was built for (recorded in checkpoint manifests).
        feature_dim: size of the output feature.
        mean, std: ``(1, 3, 1, 1)`` float buffers used as ``(x - mean) / std``.
    """

    architecture: str = ""
    feature_dim: int = 0
    #: Whether the input side must equal ``in_size`` exactly (otherwise any side >= min_size).
    strict_size: bool = False
    min_size: int = 1

    def __init__(self, in_size: int, mean: Sequence[float], std: Sequence[float]):
        super().__init__()
        if not isinstance(in_size, int) or isinstance(in_size, bool) or in_size < self.min_size:
            raise ValueError(
                f"{type(self).__name__} needs an integer in_size >= {self.min_size}; got {in_size!r}"
            )
        self.in_size = in_size
        self.register_buffer("mean", torch.tensor(list(mean), dtype=torch.float32).view(1, 3, 1, 1))
        self.register_buffer("std", torch.tensor(list(std), dtype=torch.float32).view(1, 3, 1, 1))

    def _expected(self) -> str:
        if self.strict_size:
            return f"(B, 3, {self.in_size}, {self.in_size})"
        return f"(B, 3, H, W) with H, W >= {self.min_size}"

    def check_input(self, x: torch.Tensor) -> None:
        """Raise ``ValueError`` naming the expected shape/dtype if ``x`` is not a valid batch."""
        name = self.architecture or type(self).__name__
        if not isinstance(x, torch.Tensor):
            raise ValueError(f"{name} expects a torch.Tensor {self._expected()}; got {type(x).__name__}")
        if not x.is_floating_point():
            raise ValueError(
                f"{name} expects float images in [0, 1] of shape {self._expected()}; got dtype {x.dtype} "
                "(convert uint8 frames with x.float() / 255)"
            )
        bad = x.ndim != 4 or x.shape[1] != 3
        if not bad:
            h, w = x.shape[-2:]
            if self.strict_size:
                bad = h != self.in_size or w != self.in_size
            else:
                bad = h < self.min_size or w < self.min_size
        if bad:
            raise ValueError(f"{name} expects images of shape {self._expected()}; got {tuple(x.shape)}")

    def features(self, x: torch.Tensor) -> torch.Tensor:
        """Features of already-normalised images."""
        raise NotImplementedError

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """``(B, 3, H, W)`` float images in ``[0, 1]`` -> ``(B, feature_dim)`` features."""
        self.check_input(x)
        x = (x.to(self.mean.dtype) - self.mean) / self.std
        return self.features(x)

    def spatial_features(self, x: torch.Tensor) -> torch.Tensor:
        """The last spatial map of already-normalised images, before the pooling."""
        raise NotImplementedError(f"{type(self).__name__} has no spatial map")

    def spatial_map(self, x: torch.Tensor) -> torch.Tensor:
        """``(B, 3, H, W)`` float images in ``[0, 1]`` -> ``(B, C, h, w)``: the map the pooled
        feature is computed from (what the CRL authors' downstream agents read through a linear layer)."""
        self.check_input(x)
        return self.spatial_features((x.to(self.mean.dtype) - self.mean) / self.std)

    def spatial_dim(self) -> int:
        """``C * h * w`` of :meth:`spatial_map` at ``in_size``."""
        probe = torch.zeros(1, 3, self.in_size, self.in_size, device=self.mean.device)
        with torch.no_grad():
            return int(self.spatial_map(probe).flatten(1).shape[1])


class ResNetGN(Encoder):
    """A torchvision ResNet (random init) with GroupNorm; the output is the average-pooled feature."""

    min_size = RESNET_MIN_SIZE

    def __init__(self, depth: int, in_size: int, group_norm: bool = True):
        super().__init__(in_size, IMAGENET_MEAN, IMAGENET_STD)
        builders = {18: torchvision.models.resnet18, 50: torchvision.models.resnet50}
        if depth not in builders:
            raise ValueError(f"ResNetGN depth must be one of {sorted(builders)}; got {depth}")
        net = builders[depth](weights=None)
        if group_norm:
            replace_batchnorm(net)
        self.feature_dim = int(net.fc.in_features)
        net.fc = nn.Identity()
        self.backbone = net

    def features(self, x: torch.Tensor) -> torch.Tensor:
        """Average-pooled ``(B, 512 or 2048)`` ResNet feature."""
        return self.backbone(x)

    def spatial_features(self, x: torch.Tensor) -> torch.Tensor:
        """``layer4``'s ``(B, 512 or 2048, H/32, W/32)`` map."""
        b = self.backbone
        x = b.maxpool(b.relu(b.bn1(b.conv1(x))))
        return b.layer4(b.layer3(b.layer2(b.layer1(x))))


class SmallCNN(Encoder):
    """Nature-DQN-style CNN: conv 8x8/4 (32), 4x4/2 (64), 3x3/1 (64), pool 4x4, linear 256, ReLU."""

    strict_size = True
    min_size = SMALL_CNN_MIN_SIZE

    def __init__(self, in_size: int, feature_dim: int = 256):
        super().__init__(in_size, (0.5, 0.5, 0.5), (0.5, 0.5, 0.5))
        self.feature_dim = int(feature_dim)
        self.conv = nn.Sequential(
            nn.Conv2d(3, 32, 8, stride=4),
            nn.ReLU(inplace=True),
            nn.Conv2d(32, 64, 4, stride=2),
            nn.ReLU(inplace=True),
            nn.Conv2d(64, 64, 3, stride=1),
            nn.ReLU(inplace=True),
            nn.AdaptiveAvgPool2d(4),
            nn.Flatten(),
        )
        self.fc = nn.Linear(64 * 4 * 4, self.feature_dim)

    def features(self, x: torch.Tensor) -> torch.Tensor:
        """``(B, feature_dim)`` feature after the final ReLU."""
        return F.relu(self.fc(self.conv(x)))

    def spatial_features(self, x: torch.Tensor) -> torch.Tensor:
        """The third convolution's ``(B, 64, h, w)`` map (before the 4x4 pooling and the fc)."""
        return self.conv[:6](x)


#: Registry: name -> builder ``(in_size) -> Encoder``. Tests iterate over it.
ENCODERS: dict[str, Callable[[int], Encoder]] = {
    "resnet50_gn": lambda in_size: ResNetGN(50, in_size),
    "resnet18_gn": lambda in_size: ResNetGN(18, in_size),
    "small_cnn": lambda in_size: SmallCNN(in_size),
    # torchvision's own layout with BatchNorm: the architecture ImageNet weights load into
    "resnet50": lambda in_size: ResNetGN(50, in_size, group_norm=False),
}


def make_encoder(name: str, in_size: int) -> Encoder:
    """Build the registered encoder ``name`` for ``in_size`` x ``in_size`` inputs.

    Raises:
        ValueError: unknown ``name`` (the message lists the valid names) or unusable ``in_size``.
    """
    if name not in ENCODERS:
        raise ValueError(f"unknown encoder {name!r}; valid encoders: {', '.join(sorted(ENCODERS))}")
    enc = ENCODERS[name](in_size)
    enc.architecture = name
    return enc


class ProjectionHead(nn.Module):
    """SimCLR projection head: Linear(in_dim, hidden) - ReLU - Linear(hidden, out), L2-normalised."""

    def __init__(self, in_dim: int, hidden: int = 256, out: int = 128):
        super().__init__()
        self.in_dim, self.hidden_dim, self.out_dim = int(in_dim), int(hidden), int(out)
        self.net = nn.Sequential(nn.Linear(in_dim, hidden), nn.ReLU(inplace=True), nn.Linear(hidden, out))

    def forward(self, h: torch.Tensor) -> torch.Tensor:
        """``(B, in_dim)`` features -> ``(B, out)`` unit-norm embeddings."""
        return F.normalize(self.net(h), dim=-1)
