"""A user's image folder: a deterministic split, resized frames, named errors."""

from __future__ import annotations

import numpy as np
import pytest
from PIL import Image

from crl_bench.probes.imagefolder import ImageFolderError, load_image_folder


def make_folder(root, classes=("cats", "dogs"), per_class=6, size=(40, 30)):
    """Tiny PNGs: class k is a flat colour k with noise."""
    rng = np.random.default_rng(0)
    for k, name in enumerate(classes):
        (root / name).mkdir(parents=True)
        for i in range(per_class):
            noise = rng.normal(0, 10, (size[1], size[0], 3))
            img = np.clip(np.full((size[1], size[0], 3), 60 + 120 * k) + noise, 0, 255)
            Image.fromarray(img.astype(np.uint8)).save(root / name / f"{i:02d}.png")
    return root


def test_split_is_deterministic_and_covers_every_class(tmp_path):
    root = make_folder(tmp_path / "photos")
    a, b = load_image_folder(root), load_image_folder(root)
    assert a.classes == ["cats", "dogs"]
    assert [p.name for p in a.paths] == [p.name for p in b.paths] and np.array_equal(a.part, b.part)
    for c in range(2):
        assert set(a.part[a.labels == c].tolist()) == {0, 1, 2}
    frames = a.frames(64)
    assert frames.shape == (12, 64, 64, 3) and frames.dtype == np.uint8
    assert frames[a.labels == 1].mean() > frames[a.labels == 0].mean() + 50
    assert [p.name for p in load_image_folder(root, seed=1).paths] != [p.name for p in a.paths]


def test_named_errors(tmp_path):
    with pytest.raises(ImageFolderError, match="does not exist"):
        load_image_folder(tmp_path / "missing")
    (tmp_path / "file.txt").write_text("x")
    with pytest.raises(ImageFolderError, match="not a directory"):
        load_image_folder(tmp_path / "file.txt")
    one = make_folder(tmp_path / "one", classes=("only",))
    with pytest.raises(ImageFolderError, match="at least 2 class"):
        load_image_folder(one)
    root = make_folder(tmp_path / "photos")
    (root / "empty").mkdir()
    with pytest.raises(ImageFolderError, match="class 'empty'.* 0 image"):
        load_image_folder(root)
    (root / "empty").rmdir()
    (root / "dogs" / "broken.png").write_bytes(b"not a png")
    with pytest.raises(ImageFolderError, match="broken.png"):
        load_image_folder(root).frames(32)
