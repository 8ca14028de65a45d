"""A user's folder of real photos as a probe: ``ROOT/<class>/<image>``, split deterministically.

Every class subfolder must hold at least :data:`MIN_PER_CLASS` images (png, jpg, jpeg, bmp, webp,
case-insensitive); files are sorted by name and shuffled by a seeded generator per class, then
cut 60 / 20 / 20 into fit, stop (early stopping) and test, each with at least one image. Images
are centre-cropped to a square and resized to the encoder's input size (bilinear).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

__all__ = ["IMAGE_SUFFIXES", "ImageFolderError", "ImageFolderData", "load_image_folder"]

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".webp")
MIN_PER_CLASS = 3
FRACTIONS = (0.6, 0.2)  # fit, stop; the rest is test


class ImageFolderError(ValueError):
    """An image folder that cannot serve as a probe (missing, no classes, an empty class, unreadable)."""


@dataclass
class ImageFolderData:
    """The images of a folder: ``paths`` (N,), ``labels`` (N,) into ``classes``, ``part`` (N,) 0 fit, 1 stop, 2 test."""

    root: Path
    classes: list[str]
    paths: list[Path]
    labels: np.ndarray
    part: np.ndarray

    def frames(self, size: int) -> np.ndarray:
        """All images as (N, size, size, 3) uint8 (centre crop, bilinear resize)."""
        from PIL import Image, UnidentifiedImageError

        out = np.zeros((len(self.paths), size, size, 3), dtype=np.uint8)
        for i, p in enumerate(self.paths):
            try:
                with Image.open(p) as im:
                    im = im.convert("RGB")
                    w, h = im.size
                    s = min(w, h)
                    im = im.crop(((w - s) // 2, (h - s) // 2, (w - s) // 2 + s, (h - s) // 2 + s))
                    out[i] = np.asarray(im.resize((size, size), Image.BILINEAR))
            except (OSError, UnidentifiedImageError) as e:
                raise ImageFolderError(f"{p}: not a readable image ({e})") from e
        return out


def load_image_folder(root: str | Path, seed: int = 0) -> ImageFolderData:
    """List and split an image folder of class subfolders.

    Raises:
        ImageFolderError: the folder is missing or not a directory, has fewer than two class
            subfolders, or a class holds fewer than :data:`MIN_PER_CLASS` images (the message names it).
    """
    root = Path(root)
    if not root.is_dir():
        raise ImageFolderError(f"image folder {root} does not exist or is not a directory")
    classes = sorted(d.name for d in root.iterdir() if d.is_dir() and not d.name.startswith("."))
    if len(classes) < 2:
        raise ImageFolderError(f"image folder {root} needs at least 2 class subfolders (ROOT/<class>/<image>); "
                               f"found {len(classes)}")
    paths, labels, part = [], [], []
    for c, name in enumerate(classes):
        files = sorted(p for p in (root / name).rglob("*") if p.is_file() and p.suffix.lower() in IMAGE_SUFFIXES)
        if len(files) < MIN_PER_CLASS:
            raise ImageFolderError(f"class {name!r} in {root} has {len(files)} image(s); each class needs at least "
                                   f"{MIN_PER_CLASS} ({', '.join(IMAGE_SUFFIXES)})")
        rng = np.random.default_rng(np.random.SeedSequence([seed, c]))
        files = [files[i] for i in rng.permutation(len(files))]
        n_fit = max(1, int(round(FRACTIONS[0] * len(files))))
        n_stop = max(1, int(round(FRACTIONS[1] * len(files))))
        n_fit = min(n_fit, len(files) - n_stop - 1)
        for i, p in enumerate(files):
            paths.append(p)
            labels.append(c)
            part.append(0 if i < n_fit else 1 if i < n_fit + n_stop else 2)
    return ImageFolderData(root, classes, paths, np.asarray(labels, np.int64), np.asarray(part, np.int8))
