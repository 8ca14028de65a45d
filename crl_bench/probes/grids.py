"""Nearest-neighbour image grids (the paper's Figure 6) for a fixed query set.

Queries are test-house frames of the ``room`` set, one per room type present and then more,
drawn by a seeded generator, so every encoder shows the same queries; neighbours are the most
cosine-similar frames of the val houses (fit and stop parts). A green frame marks a neighbour of
the query's room type, a red one another type.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from crl_bench.probes.labels import ROOM_TYPES

__all__ = ["grid_queries", "neighbour_grid"]


def grid_queries(room: dict[str, np.ndarray], n: int = 8, seed: int = 0) -> np.ndarray:
    """Indices of the fixed query frames in the ``room`` set (test part)."""
    rng = np.random.default_rng(np.random.SeedSequence([seed, 6]))
    test = np.nonzero(room["part"] == 2)[0]
    types = room["room_type"][test]
    picks = [int(rng.choice(test[types == t])) for t in np.unique(types)][:n]
    rest = [int(i) for i in rng.permutation(test) if int(i) not in picks]
    return np.asarray(picks + rest[: n - len(picks)], dtype=np.int64)


def neighbour_grid(features: np.ndarray, room: dict[str, np.ndarray], out: str | Path, title: str = "",
                   n_queries: int = 8, k: int = 6, seed: int = 0, scale: int = 2) -> Path:
    """Write a PNG: one row per query (query, then its ``k`` nearest val-house frames).

    Args:
        features: features (N, D) of the ``room`` set's frames.
        room: the ``room`` set (frames, part, room_type).
        out: PNG path.
        title: text at the top (e.g. the encoder).
        n_queries, k: rows and neighbours per row.
        seed: seed of the query set.
        scale: integer upscaling of each frame.
    """
    from PIL import Image, ImageDraw

    f = features / (np.linalg.norm(features, axis=1, keepdims=True) + 1e-12)
    queries = grid_queries(room, n_queries, seed)
    bank = np.nonzero(room["part"] < 2)[0]
    s = room["frames"].shape[1] * scale
    pad, head, label = 4, 18, 12
    width = pad + (k + 1) * (s + pad) + pad
    height = head + len(queries) * (s + label + pad) + pad
    canvas = Image.new("RGB", (width, height), (255, 255, 255))
    draw = ImageDraw.Draw(canvas)
    draw.text((pad, 3), title, fill=(0, 0, 0))

    def tile(i: int):
        return Image.fromarray(room["frames"][i]).resize((s, s), Image.NEAREST)

    for row, q in enumerate(queries):
        y = head + row * (s + label + pad)
        nn = bank[np.argsort(-(f[bank] @ f[q]), kind="stable")[:k]]
        canvas.paste(tile(q), (pad, y + label))
        draw.text((pad, y), f"query: {ROOM_TYPES[room['room_type'][q]]}", fill=(0, 0, 0))
        for j, i in enumerate(nn):
            x = pad + (j + 1) * (s + pad) + pad
            same = room["room_type"][i] == room["room_type"][q]
            draw.rectangle((x - 2, y + label - 2, x + s + 1, y + label + s + 1),
                           fill=(40, 160, 60) if same else (200, 50, 40))
            canvas.paste(tile(i), (x, y + label))
            draw.text((x, y), ROOM_TYPES[room["room_type"][i]], fill=(0, 0, 0))
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    canvas.save(out)
    return out
