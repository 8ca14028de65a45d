"""Batched image augmentations for contrastive representation learning (SimCLR's; docs/fidelity.md).

Everything is vectorised over the batch: each sample draws its own random parameters, the work
stays on the input's device, and there is no per-image Python loop.

- :class:`SimCLRAugment`: the SimCLR pipeline with the CRL authors' settings (yilundu/crl):
  random resized crop (area 0.3-1.0), horizontal flip, colour jitter ``(0.8s, 0.8s, 0.8s, 0.4s)``
  with probability 0.8, grayscale with probability 0.2. Crop and flip are one
  ``affine_grid`` + ``grid_sample`` (bilinear, no antialiasing, unlike torchvision's tensor
  resize); hue is an exact HSV rotation as in torchvision (not a YIQ approximation).
- :class:`RandomShift`: the ATC / DrQ random shift (replicate-pad by ``pad``, crop back at a random
  integer offset per sample), exact integer indexing, any channel count and dtype.
- :func:`two_views`: two independent augmentations of the same batch.

Pass a seeded ``torch.Generator`` for reproducible output: same seed, same device, same result.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
import torch.nn.functional as F

__all__ = ["SimCLRAugmentConfig", "SimCLRAugment", "RandomShift", "two_views", "to_float_chw"]

_LUMA = (0.299, 0.587, 0.114)  # ITU-R 601-2 luma weights, as torchvision's rgb_to_grayscale
_CROP_ATTEMPTS = 10  # torchvision's RandomResizedCrop tries 10 boxes before its fallback


@dataclass
class SimCLRAugmentConfig:
    """Parameters of :class:`SimCLRAugment`; defaults are the CRL authors' except ``jitter_strength``."""

    crop_scale: tuple[float, float] = (0.3, 1.0)
    """Range of the crop's area as a fraction of the image (CRL authors' code; SimCLR uses 0.08-1)."""
    crop_ratio: tuple[float, float] = (3 / 4, 4 / 3)
    """Range of the crop's aspect ratio w/h, sampled log-uniformly (torchvision's default)."""
    flip_prob: float = 0.5
    """Probability of a horizontal flip, per sample."""
    jitter_strength: float = 1.0
    """Colour-jitter strength s: brightness/contrast/saturation 0.8s, hue 0.4s. The authors' code
    used s = 1.2 (hue 0.48); we default to 1.0. Hue must stay <= 0.5, so s <= 1.25."""
    jitter_prob: float = 0.8
    """Probability of applying colour jitter, per sample."""
    grayscale_prob: float = 0.2
    """Probability of converting to grayscale (ITU-R 601 luma, replicated to 3 channels), per sample."""
    out_size: int | None = None
    """Side of the square output; None: the input's ``min(H, W)`` (the input size for square input)."""

    def __post_init__(self) -> None:
        lo, hi = self.crop_scale
        if not 0.0 < lo <= hi <= 1.0:
            raise ValueError(f"crop_scale must satisfy 0 < lo <= hi <= 1, got {self.crop_scale}")
        lo, hi = self.crop_ratio
        if not 0.0 < lo <= hi:
            raise ValueError(f"crop_ratio must satisfy 0 < lo <= hi, got {self.crop_ratio}")
        for name in ("flip_prob", "jitter_prob", "grayscale_prob"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ValueError(f"{name} must be in [0, 1], got {getattr(self, name)}")
        if not 0.0 <= self.hue <= 0.5:
            raise ValueError(f"jitter_strength must be in [0, 1.25] (hue 0.4s <= 0.5), got {self.jitter_strength}")
        if self.out_size is not None and self.out_size < 1:
            raise ValueError(f"out_size must be positive, got {self.out_size}")

    @property
    def brightness(self) -> float:
        """Brightness jitter b: factor uniform in [max(0, 1 - b), 1 + b]."""
        return 0.8 * self.jitter_strength

    @property
    def contrast(self) -> float:
        """Contrast jitter c: factor uniform in [max(0, 1 - c), 1 + c]."""
        return 0.8 * self.jitter_strength

    @property
    def saturation(self) -> float:
        """Saturation jitter: factor uniform in [max(0, 1 - s), 1 + s]."""
        return 0.8 * self.jitter_strength

    @property
    def hue(self) -> float:
        """Hue jitter h: shift uniform in [-h, h] (fraction of a full turn)."""
        return 0.4 * self.jitter_strength


def to_float_chw(x: torch.Tensor) -> torch.Tensor:
    """Images as float (B, 3, H, W) in [0, 1].

    Accepts floating (B, 3, H, W) in [0, 1] (returned as is), or uint8 (B, H, W, 3) or
    (B, 3, H, W), divided by 255 to float32. A uint8 tensor with 3 in both dims 1 and 3 is read
    as channels-first. Raises ValueError naming the expected shapes otherwise.
    """
    expected = "float (B, 3, H, W) in [0, 1], or uint8 (B, H, W, 3) / (B, 3, H, W)"
    if x.ndim != 4:
        raise ValueError(f"expected {expected}; got shape {tuple(x.shape)} ({x.ndim} dims)")
    if x.dtype == torch.uint8:
        if x.shape[1] != 3:
            if x.shape[3] != 3:
                raise ValueError(f"expected {expected}; got uint8 shape {tuple(x.shape)}")
            x = x.permute(0, 3, 1, 2)
        return x.float().div_(255.0)
    if not x.is_floating_point():
        raise ValueError(f"expected {expected}; got dtype {x.dtype} with shape {tuple(x.shape)}")
    if x.shape[1] != 3:
        raise ValueError(f"expected {expected}; got float shape {tuple(x.shape)} (channels must be dim 1)")
    return x


def frames_to_float_chw(frames: torch.Tensor) -> torch.Tensor:
    """uint8 (..., H, W, 3) frames (any leading dims, e.g. a rollout's (T, N)) -> float (B, 3, H, W)
    in [0, 1], the leading dims flattened into B."""
    if frames.dtype != torch.uint8 or frames.shape[-1] != 3:
        raise ValueError(f"expected uint8 frames (..., H, W, 3), got {tuple(frames.shape)} {frames.dtype}")
    return to_float_chw(frames.reshape(-1, *frames.shape[-3:]))


def _rand(shape: tuple[int, ...], like: torch.Tensor, generator: torch.Generator | None) -> torch.Tensor:
    """Uniform [0, 1) float32 draws on ``like``'s device (drawn on the generator's device, then moved)."""
    device = generator.device if generator is not None else like.device
    return torch.rand(shape, generator=generator, device=device).to(like.device)


def _gray(x: torch.Tensor) -> torch.Tensor:
    """(B, 1, H, W) ITU-R 601 luma of (B, 3, H, W) RGB."""
    return _LUMA[0] * x[:, 0:1] + _LUMA[1] * x[:, 1:2] + _LUMA[2] * x[:, 2:3]


def _adjust_hue(x: torch.Tensor, shift: torch.Tensor) -> torch.Tensor:
    """Rotate the HSV hue of (B, 3, H, W) RGB by ``shift`` (B, 1, 1, 1) turns, keeping S and V.

    Exact RGB -> HSV -> RGB (same result as torchvision's ``adjust_hue``), fused: with
    v = max, d = max - min (= v * s) and the hue h in sextants, channel n in (5, 3, 1) for (R, G, B)
    is ``v - d * clamp(min(k, 4 - k), 0, 1)`` with ``k = (n + h) mod 6``. Written for speed on one
    CPU thread (``amax``/``amin`` instead of ``max``/``min`` with indices, one division, ``k - 6
    floor(k / 6)`` for the modulo, in-place steps): 2x faster than the direct transcription, the
    same pictures to 1e-6.
    """
    r, g, b = x.unbind(1)
    maxc = x.amax(1)
    d = maxc - x.amin(1)
    num = torch.where(maxc == r, g - b, torch.where(maxc == g, (b - r).add_(d, alpha=2.0), (r - g).add_(d, alpha=4.0)))
    h = num.div_(torch.where(d > 0, d, 1.0)).add_(6.0 * shift[:, 0]).unsqueeze(1)  # (B, 1, H, W), in sextants
    n = torch.tensor([5.0, 3.0, 1.0], dtype=x.dtype, device=x.device).view(1, 3, 1, 1)
    k = n + h
    k = k.sub_(torch.floor(k / 6.0).mul_(6.0))
    return maxc.unsqueeze(1) - d.unsqueeze(1) * torch.minimum(k, 4.0 - k).clamp_(0.0, 1.0)


def _colour_ops(x: torch.Tensor, factors: torch.Tensor, order: list[int]) -> torch.Tensor:
    """Apply torchvision's colour-jitter ops to (B, 3, H, W) in [0, 1] with per-sample parameters.

    ``factors`` (B, 4): brightness, contrast, saturation factors and hue shift; ``order``: a
    permutation of ``[0, 1, 2, 3]`` (brightness, contrast, saturation, hue). Each op clamps to [0, 1].
    """
    f = factors.to(x.dtype).view(-1, 4, 1, 1)
    y = x
    for op in order:
        if op == 0:
            y = (y * f[:, 0:1]).clamp_(0.0, 1.0)
        elif op == 1:
            mean = _gray(y).mean((1, 2, 3), keepdim=True)
            y = torch.lerp(mean, y, f[:, 1:2]).clamp_(0.0, 1.0)
        elif op == 2:
            y = torch.lerp(_gray(y), y, f[:, 2:3]).clamp_(0.0, 1.0)
        else:
            y = _adjust_hue(y, f[:, 3:4]).clamp_(0.0, 1.0)
    return y


class SimCLRAugment(torch.nn.Module):
    """SimCLR augmentation of a batch, with independent random parameters per sample.

    Order: random resized crop + horizontal flip (one bilinear ``grid_sample``, border padding),
    colour jitter (probability ``jitter_prob``; brightness, contrast, saturation, hue in one random
    order drawn per batch, where torchvision draws one per call), grayscale (probability
    ``grayscale_prob``), clamp to [0, 1]. The crop box is sampled like torchvision's
    ``RandomResizedCrop``: up to 10 tries of an area fraction uniform in ``crop_scale`` and a
    log-uniform aspect ratio, rounded to whole pixels, the first that fits the image wins; else a
    centre crop with the ratio clipped to ``crop_ratio``. The offset is a uniform integer. The box is
    resampled as a continuous region, so when upsampling the outermost output pixels blend up to half
    a pixel of the image just outside the box (torchvision's resize clamps to the box instead).

    Input: float (B, 3, H, W) in [0, 1], or uint8 (B, H, W, 3) / (B, 3, H, W) (divided by 255).
    Non-square input is allowed. Output: float (B, 3, out, out) in [0, 1], out = ``out_size``.
    """

    def __init__(self, cfg: SimCLRAugmentConfig | None = None, out_size: int | None = None) -> None:
        """``out_size`` overrides ``cfg.out_size`` when given."""
        super().__init__()
        self.cfg = cfg if cfg is not None else SimCLRAugmentConfig()
        self.out_size = out_size if out_size is not None else self.cfg.out_size
        if self.out_size is not None and self.out_size < 1:
            raise ValueError(f"out_size must be positive, got {self.out_size}")

    def sample_crops(self, b: int, h: int, w: int, like: torch.Tensor, generator: torch.Generator | None = None):
        """Crop boxes for ``b`` images of size (h, w): int64 tensors (top, left, height, width), each (b,)."""
        cfg = self.cfg
        area = h * w
        u = _rand((4, b, _CROP_ATTEMPTS), like, generator)
        frac = cfg.crop_scale[0] + (cfg.crop_scale[1] - cfg.crop_scale[0]) * u[0]
        log_lo, log_hi = math.log(cfg.crop_ratio[0]), math.log(cfg.crop_ratio[1])
        ratio = torch.exp(log_lo + (log_hi - log_lo) * u[1])
        cw = torch.round(torch.sqrt(frac * area * ratio)).long()
        ch = torch.round(torch.sqrt(frac * area / ratio)).long()
        ok = (cw > 0) & (cw <= w) & (ch > 0) & (ch <= h)
        first = ok.to(torch.uint8).argmax(1, keepdim=True)  # first fitting try (0 when none fits)
        cw, ch = cw.gather(1, first)[:, 0], ch.gather(1, first)[:, 0]
        # torchvision's fallback: the whole image, or a centre crop with the ratio clipped.
        in_ratio = w / h
        if in_ratio < cfg.crop_ratio[0]:
            fw, fh = w, int(round(w / cfg.crop_ratio[0]))
        elif in_ratio > cfg.crop_ratio[1]:
            fw, fh = int(round(h * cfg.crop_ratio[1])), h
        else:
            fw, fh = w, h
        any_ok = ok.any(1)
        cw = torch.where(any_ok, cw, torch.full_like(cw, fw))
        ch = torch.where(any_ok, ch, torch.full_like(ch, fh))
        top = torch.floor(u[2, :, 0] * (h - ch + 1).float()).long().clamp(max=h - ch)
        left = torch.floor(u[3, :, 0] * (w - cw + 1).float()).long().clamp(max=w - cw)
        fallback = ~any_ok  # torchvision centres the fallback crop
        top = torch.where(fallback, (h - ch) // 2, top)
        left = torch.where(fallback, (w - cw) // 2, left)
        return top, left, ch, cw

    def _crop_flip(self, x: torch.Tensor, out: int, generator: torch.Generator | None) -> torch.Tensor:
        b, _, h, w = x.shape
        top, left, ch, cw = self.sample_crops(b, h, w, x, generator)
        flip = _rand((b,), x, generator) < self.cfg.flip_prob
        # Normalised coords (align_corners=False): pixel edges [k, k+n) map to [2k/N - 1, 2(k+n)/N - 1].
        sx = cw.to(x.dtype) / w * torch.where(flip, -1.0, 1.0).to(x.dtype)
        sy = ch.to(x.dtype) / h
        cx = (2 * left + cw).to(x.dtype) / w - 1.0
        cy = (2 * top + ch).to(x.dtype) / h - 1.0
        # affine_grid's grid for the axis-aligned theta [[sx, 0, cx], [0, sy, cy]], built by broadcasting
        # (affine_grid's batched matmul cost as much as the sampling itself)
        base = (2.0 * torch.arange(out, dtype=x.dtype, device=x.device) + 1.0) / out - 1.0  # pixel centres
        gx = (sx[:, None] * base + cx[:, None])[:, None, :].expand(b, out, out)
        gy = (sy[:, None] * base + cy[:, None])[:, :, None].expand(b, out, out)
        grid = torch.stack((gx, gy), dim=-1)
        return F.grid_sample(x, grid, mode="bilinear", padding_mode="border", align_corners=False)

    def _jitter(self, x: torch.Tensor, generator: torch.Generator | None) -> torch.Tensor:
        cfg = self.cfg
        b = x.shape[0]
        u = _rand((5, b), x, generator)
        apply = u[4] < cfg.jitter_prob
        lo = [max(0.0, 1.0 - a) for a in (cfg.brightness, cfg.contrast, cfg.saturation)]
        hi = [1.0 + a for a in (cfg.brightness, cfg.contrast, cfg.saturation)]
        factors = torch.stack([lo[k] + (hi[k] - lo[k]) * u[k] for k in range(3)] + [(2.0 * u[3] - 1.0) * cfg.hue], 1)
        perm = torch.randperm(4, generator=generator, device=generator.device if generator else "cpu").tolist()
        amounts = (cfg.brightness, cfg.contrast, cfg.saturation, cfg.hue)
        order = [op for op in perm if amounts[op] > 0]  # a zero amount is the identity: skip it
        idx = apply.nonzero()[:, 0]  # only the samples drawn for jitter do the work
        out = x.clone()
        out[idx] = _colour_ops(x[idx], factors[idx], order)
        return out

    def forward(self, x: torch.Tensor, generator: torch.Generator | None = None) -> torch.Tensor:
        """Augment a batch; see the class docstring for accepted shapes. Returns (B, 3, out, out) float."""
        x = to_float_chw(x)
        b, _, h, w = x.shape
        out = self.out_size if self.out_size is not None else min(h, w)
        y = self._crop_flip(x, out, generator)
        if self.cfg.jitter_prob > 0:
            y = self._jitter(y, generator)
        if self.cfg.grayscale_prob > 0:
            gray = _rand((b,), y, generator) < self.cfg.grayscale_prob
            y = torch.where(gray.view(b, 1, 1, 1), _gray(y).expand_as(y), y)
        return y.clamp(0.0, 1.0)


def two_views(
    x: torch.Tensor, aug: SimCLRAugment, generator: torch.Generator | None = None
) -> tuple[torch.Tensor, torch.Tensor]:
    """Two independent augmentations ``(v1, v2)`` of the same batch (the SimCLR positive pairs)."""
    return aug(x, generator), aug(x, generator)


class RandomShift(torch.nn.Module):
    """ATC / DrQ random shift: replicate-pad by ``pad`` pixels, crop back to (H, W) at a random offset.

    Each sample gets its own integer offsets in [0, 2 * pad] for rows and columns. Implemented with
    exact integer indexing, so any (B, C, H, W) tensor works (stacked frames, uint8 or float) and the
    output has the input's shape and dtype. ``pad = 0`` is the identity.
    """

    def __init__(self, pad: int = 4) -> None:
        """``pad``: maximum shift in pixels (ATC and DrQ use 4)."""
        super().__init__()
        if pad < 0:
            raise ValueError(f"pad must be >= 0, got {pad}")
        self.pad = pad

    def forward(self, x: torch.Tensor, generator: torch.Generator | None = None) -> torch.Tensor:
        """Shift every image of a (B, C, H, W) batch by its own random integer offset."""
        if x.ndim != 4:
            raise ValueError(f"expected (B, C, H, W); got shape {tuple(x.shape)}")
        if self.pad == 0:
            return x
        b, _, h, w = x.shape
        p = self.pad
        padded = F.pad(x if x.is_floating_point() else x.float(), (p, p, p, p), mode="replicate").to(x.dtype)
        u = _rand((2, b), x, generator)
        dy = torch.floor(u[0] * (2 * p + 1)).long().clamp(max=2 * p)
        dx = torch.floor(u[1] * (2 * p + 1)).long().clamp(max=2 * p)
        rows = (dy[:, None] + torch.arange(h, device=x.device))[:, :, None]  # (B, H, 1)
        cols = (dx[:, None] + torch.arange(w, device=x.device))[:, None, :]  # (B, 1, W)
        bidx = torch.arange(b, device=x.device)[:, None, None]
        return padded[bidx, :, rows, cols].permute(0, 3, 1, 2).contiguous()  # (B, H, W, C) -> (B, C, H, W)
