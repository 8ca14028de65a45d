"""Triangle meshes with UVs, built from numpy: the geometry every house is made of.

Everything in a house (walls, floors, furniture) is a :class:`Mesh`. Meshes that share a material
are merged into one draw call (:func:`merge`), which is what keeps CPU rendering fast.

Conventions: metres, z up, UVs in metres divided by a texture's tile size (so textures repeat at a
fixed physical scale instead of stretching with the surface).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class Mesh:
    """An indexed triangle mesh with per-vertex normals and UVs."""

    vertices: np.ndarray  # (N, 3) float32
    faces: np.ndarray  # (M, 3) uint32, counter-clockwise seen from outside
    normals: np.ndarray  # (N, 3) float32
    uvs: np.ndarray  # (N, 2) float32

    def transformed(self, yaw: float = 0.0, offset=(0.0, 0.0, 0.0)) -> Mesh:
        """Rotate by ``yaw`` (radians, about z) then translate by ``offset``."""
        c, s = np.cos(yaw), np.sin(yaw)
        rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]], dtype=np.float32)
        v = self.vertices @ rot.T + np.asarray(offset, dtype=np.float32)
        n = self.normals @ rot.T
        return Mesh(v.astype(np.float32), self.faces.copy(), n.astype(np.float32), self.uvs.copy())


def merge(meshes: list[Mesh]) -> Mesh:
    """Concatenate meshes into one (face indices re-based)."""
    if not meshes:
        raise ValueError("merge() needs at least one mesh")
    offsets = np.cumsum([0] + [len(m.vertices) for m in meshes[:-1]])
    return Mesh(
        np.concatenate([m.vertices for m in meshes]).astype(np.float32),
        np.concatenate([m.faces + o for m, o in zip(meshes, offsets)]).astype(np.uint32),
        np.concatenate([m.normals for m in meshes]).astype(np.float32),
        np.concatenate([m.uvs for m in meshes]).astype(np.float32),
    )


# The six faces of a unit cube: (normal axis, sign, the two in-plane axes used for UVs).
_FACES = [(0, 1.0, 1, 2), (0, -1.0, 1, 2), (1, 1.0, 0, 2), (1, -1.0, 0, 2), (2, 1.0, 0, 1), (2, -1.0, 0, 1)]


_CORNER_SIGNS = np.array([(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)])  # (da, db) of a face's corners
_FACE_TABLE = np.array(_FACES)  # (6, 4): axis, sign, a, b
# (e_a x e_b) . e_axis per face: with it, whether (0, 1, 2) faces along +n is the sign of
# h[a] * h[b] * sign * _FACE_HANDEDNESS (the cross product of the face's first two edges, in closed form)
_FACE_HANDEDNESS = np.array([np.dot(np.cross(np.eye(3)[int(a)], np.eye(3)[int(b)]), np.eye(3)[int(ax)])
                             for ax, _, a, b in _FACES])


def box(center, half_size, uv_scale: float = 1.0, faces: tuple[int, ...] = (0, 1, 2, 3, 4, 5)) -> Mesh:
    """An axis-aligned box; ``faces`` picks which of +x,-x,+y,-y,+z,-z to emit.

    UVs are world-scale: one texture repeat per ``uv_scale`` metres. Four corners per face
    (counter-clockwise in the face's (a, b) axes), two triangles facing along the face's normal.
    """
    c = np.asarray(center, dtype=np.float64)
    h = np.asarray(half_size, dtype=np.float64)
    idx = np.asarray(faces, dtype=np.int64).reshape(-1)
    table = _FACE_TABLE[idx]
    sign = table[:, 1]
    axis, a, b = (table[:, k].astype(np.int64) for k in (0, 2, 3))
    nf = len(idx)
    face, corner = np.arange(nf)[:, None], np.arange(4)[None, :]
    offset = np.zeros((nf, 4, 3))
    offset[face, corner, axis[:, None]] = (sign * h[axis])[:, None]
    offset[face, corner, a[:, None]] = _CORNER_SIGNS[None, :, 0] * h[a][:, None]
    offset[face, corner, b[:, None]] = _CORNER_SIGNS[None, :, 1] * h[b][:, None]
    corners = c + offset  # one term added to each coordinate, as c[k] + term
    normals = np.zeros((nf, 4, 3))
    normals[face, corner, axis[:, None]] = sign[:, None]
    uvs = np.stack([corners[face, corner, a[:, None]], corners[face, corner, b[:, None]]], axis=-1) / uv_scale
    along_n = h[a] * h[b] * sign * _FACE_HANDEDNESS[idx] > 0
    order = np.where(along_n[:, None, None], np.array([[0, 1, 2], [0, 2, 3]]), np.array([[0, 2, 1], [0, 3, 2]]))
    tris = order + 4 * np.arange(nf)[:, None, None]
    return Mesh(
        corners.reshape(-1, 3).astype(np.float32),
        tris.reshape(-1, 3).astype(np.uint32),
        normals.reshape(-1, 3).astype(np.float32),
        uvs.reshape(-1, 2).astype(np.float32),
    )


def cylinder(center, radius: float, half_height: float, segments: int = 16, uv_scale: float = 1.0) -> Mesh:
    """A z-aligned closed cylinder centred at ``center``."""
    c = np.asarray(center, dtype=np.float64)
    ang = np.linspace(0.0, 2 * np.pi, segments, endpoint=False)
    ring = np.stack([np.cos(ang), np.sin(ang)], axis=1)
    verts, norms, uvs, tris = [], [], [], []
    # side
    for k in range(segments):
        k2 = (k + 1) % segments
        base = len(verts)
        for kk, z in ((k, -1), (k2, -1), (k2, 1), (k, 1)):
            p = c + np.array([radius * ring[kk, 0], radius * ring[kk, 1], z * half_height])
            verts.append(p)
            norms.append([ring[kk, 0], ring[kk, 1], 0.0])
            uvs.append([ang[kk] * radius / uv_scale, p[2] / uv_scale])
        tris.extend([[base, base + 1, base + 2], [base, base + 2, base + 3]])
    # caps
    for sign in (1.0, -1.0):
        base = len(verts)
        verts.append(c + np.array([0, 0, sign * half_height]))
        norms.append([0, 0, sign])
        uvs.append([c[0] / uv_scale, c[1] / uv_scale])
        for k in range(segments):
            p = c + np.array([radius * ring[k, 0], radius * ring[k, 1], sign * half_height])
            verts.append(p)
            norms.append([0, 0, sign])
            uvs.append([p[0] / uv_scale, p[1] / uv_scale])
        for k in range(segments):
            a, b = base + 1 + k, base + 1 + (k + 1) % segments
            tris.append([base, a, b] if sign > 0 else [base, b, a])
    return Mesh(
        np.array(verts, dtype=np.float32),
        np.array(tris, dtype=np.uint32),
        np.array(norms, dtype=np.float32),
        np.array(uvs, dtype=np.float32),
    )


def sphere(center, radius: float, rings: int = 8, segments: int = 12) -> Mesh:
    """A UV sphere (used for plant foliage, lamp shades and the like)."""
    c = np.asarray(center, dtype=np.float64)
    verts, norms, uvs, tris = [], [], [], []
    for i in range(rings + 1):
        theta = np.pi * i / rings
        for j in range(segments + 1):
            phi = 2 * np.pi * j / segments
            n = np.array([np.sin(theta) * np.cos(phi), np.sin(theta) * np.sin(phi), np.cos(theta)])
            verts.append(c + radius * n)
            norms.append(n)
            uvs.append([j / segments, i / rings])
    w = segments + 1
    for i in range(rings):
        for j in range(segments):
            a, b, cc, d = i * w + j, i * w + j + 1, (i + 1) * w + j + 1, (i + 1) * w + j
            tris.extend([[a, d, cc], [a, cc, b]])
    return Mesh(
        np.array(verts, dtype=np.float32),
        np.array(tris, dtype=np.uint32),
        np.array(norms, dtype=np.float32),
        np.array(uvs, dtype=np.float32),
    )
