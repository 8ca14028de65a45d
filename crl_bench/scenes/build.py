"""Turn a :class:`~crl_bench.scenes.house.House` into render geometry and SAPIEN actors.

All static geometry of a house is merged into one triangle mesh per material (floors and walls per
room, one ceiling, one mesh per furniture material and colour): a house costs one draw call per
material group, some 60-120. With ``atlas=True`` (for the ``lambert`` camera shader, which can
read it) the whole house is one mesh and one draw call: every group's texture goes into one
texture atlas and the group's UVs carry which cell to sample (:func:`atlas_shape`). The same
shapes serve the ManiSkill tasks (:func:`build_house_actor`) and the raw-SAPIEN benchmark
(:func:`add_house_to_sapien_scene`).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import sapien

from crl_bench.scenes import mesh as M
from crl_bench.scenes import textures
from crl_bench.scenes.house import House, room_door_gaps, room_wall_segments, room_wall_sides


@dataclass(frozen=True)
class MaterialKey:
    """What a group of triangles looks like: texture family, colour, texture seed."""

    family: str
    color: tuple[float, float, float]
    seed: int


def house_mesh_groups(house: House) -> dict[MaterialKey, M.Mesh]:
    """All geometry of a house, merged per material."""
    cfg = house.config
    groups: dict[MaterialKey, list[M.Mesh]] = {}

    def add(key: MaterialKey, mesh: M.Mesh) -> None:
        groups.setdefault(key, []).append(mesh)

    h = cfg.wall_height
    for room in house.rooms:
        x0, y0, x1, y1 = room.bounds
        fam = room.floor_family
        add(MaterialKey(fam, room.floor_color, room.texture_seed),
            M.box(((x0 + x1) / 2, (y0 + y1) / 2, -0.005), ((x1 - x0) / 2, (y1 - y0) / 2, 0.005),
                  uv_scale=textures.TILE_SIZE_M[fam], faces=(4,)))
    wall_keys = {r.id: MaterialKey(r.wall_family, r.wall_color, r.texture_seed + 1) for r in house.rooms}
    for room, side, (sx0, sy0, sx1, sy1) in room_wall_sides(house.rooms, cfg):
        key = wall_keys[room.id]
        uv = textures.TILE_SIZE_M[key.family]
        horizontal = side in ("south", "north")

        def slab(lo, hi, z0, z1, _h=horizontal, _s=(sx0, sy0, sx1, sy1), uv=uv):
            bx0, by0, bx1, by1 = (lo, _s[1], hi, _s[3]) if _h else (_s[0], lo, _s[2], hi)
            return M.box(((bx0 + bx1) / 2, (by0 + by1) / 2, (z0 + z1) / 2),
                         ((bx1 - bx0) / 2, (by1 - by0) / 2, (z1 - z0) / 2), uv_scale=uv, faces=(0, 1, 2, 3))

        for lo, hi in room_wall_segments(room, side, house.doors):
            add(key, slab(lo, hi, 0.0, h))
        for lo, hi in room_door_gaps(room, side, house.doors):
            add(key, slab(lo, hi, cfg.door_height, h))
    w, d = house.size
    add(MaterialKey("plaster", (0.92, 0.92, 0.9), 0),
        M.box((w / 2, d / 2, h + 0.005), (w / 2, d / 2, 0.005), uv_scale=textures.TILE_SIZE_M["plaster"],
              faces=(5,)))
    for obj in house.objects:
        model = obj.model()
        for part in model.parts:
            mesh = part.mesh.transformed(obj.yaw, (obj.position[0], obj.position[1], 0.0))
            color = tuple(round(float(c), 2) for c in part.color[:3])
            add(MaterialKey(part.material, color, 0), mesh)
    return {k: M.merge(v) for k, v in groups.items()}


_TEXTURES: dict[MaterialKey, sapien.render.RenderTexture2D] = {}


def render_material(key: MaterialKey) -> sapien.render.RenderMaterial:
    """A SAPIEN material for a key; its texture is made once per process."""
    mat = sapien.render.RenderMaterial(base_color=[1.0, 1.0, 1.0, 1.0], roughness=0.9, specular=0.1)
    if key not in _TEXTURES:
        img = textures.make_texture(key.family, key.seed, key.color)
        _TEXTURES[key] = sapien.render.RenderTexture2D(np.ascontiguousarray(img), "R8G8B8A8Unorm",
                                                       mipmap_levels=4, srgb=True)
    mat.base_color_texture = _TEXTURES[key]
    return mat


ATLAS_COLUMNS = 16
"""Cells per row of a house's texture atlas."""
ATLAS_CELL = 64
"""Texels per side of a texture in the atlas (:func:`textures.make_texture`'s default size)."""
ATLAS_PAD = 8
"""Texels of wrapped-around texture on each side of a cell, so bilinear filtering and the 4 mip
levels (80 -> 10 texels per cell) never read a neighbouring cell."""
ATLAS_UV_STRIDE = 64.0
"""UV units from one cell's coordinates to the next: a group's UVs are shifted by whole repeats to
start in [0, 1) and then by ``stride * (column, row)``; the shader recovers the cell and the
repeat from them. Must exceed a group's UV extent (the largest seen: 22 repeats)."""


def _atlas_image(images: list[np.ndarray]) -> np.ndarray:
    """Pack (64, 64, 4) textures into one atlas image, each wrapped by ``ATLAS_PAD`` texels."""
    stride = ATLAS_CELL + 2 * ATLAS_PAD
    rows = -(-len(images) // ATLAS_COLUMNS)
    atlas = np.zeros((rows * stride, ATLAS_COLUMNS * stride, 4), dtype=np.uint8)
    for i, img in enumerate(images):
        if img.shape != (ATLAS_CELL, ATLAS_CELL, 4):
            raise ValueError(f"atlas textures must be {ATLAS_CELL}x{ATLAS_CELL} RGBA, got {img.shape}")
        r, c = divmod(i, ATLAS_COLUMNS)
        atlas[r * stride:(r + 1) * stride, c * stride:(c + 1) * stride] = np.pad(
            img, ((ATLAS_PAD, ATLAS_PAD), (ATLAS_PAD, ATLAS_PAD), (0, 0)), mode="wrap")
    return atlas


def atlas_uvs(uvs: np.ndarray, cell: int) -> np.ndarray:
    """A group's UVs moved to atlas cell ``cell``: shifted by whole repeats to start in [0, 1),
    then by ``ATLAS_UV_STRIDE`` per column and row (the lambert shader undoes both)."""
    local = uvs - np.floor(uvs.min(axis=0))
    if local.max() >= ATLAS_UV_STRIDE:
        raise ValueError(f"a material group spans {local.max():.1f} texture repeats, more than the atlas "
                         f"UV stride {ATLAS_UV_STRIDE}")
    r, c = divmod(cell, ATLAS_COLUMNS)
    return (local + ATLAS_UV_STRIDE * np.array([c, r])).astype(np.float32)


def atlas_shape(house: House) -> sapien.render.RenderShapeTriangleMesh:
    """The whole house as one render shape whose texture is an atlas of all its groups' textures.

    The material marks itself as an atlas with ``ior = -ATLAS_UV_STRIDE`` (a value no physical
    material has); only a shader that reads that mark (``assets/shaders/lambert``) draws it right.
    """
    groups = house_mesh_groups(house)
    texture = _atlas_texture(tuple(groups))
    mesh = M.merge([M.Mesh(m.vertices, m.faces, m.normals, atlas_uvs(m.uvs, i)) for i, m in enumerate(groups.values())])
    mat = sapien.render.RenderMaterial(base_color=[1.0, 1.0, 1.0, 1.0], roughness=0.9, specular=0.1)
    mat.ior = -ATLAS_UV_STRIDE
    mat.base_color_texture = texture
    return sapien.render.RenderShapeTriangleMesh(mesh.vertices, mesh.faces, mesh.normals, mesh.uvs, mat)


@lru_cache(maxsize=8)  # the atlases of the last 8 houses (~4.4 MB each with mip levels)
def _atlas_texture(keys: tuple[MaterialKey, ...]) -> sapien.render.RenderTexture2D:
    """The atlas texture of a house's material groups, in their order."""
    images = [textures.make_texture(k.family, k.seed, k.color, size=ATLAS_CELL) for k in keys]
    return sapien.render.RenderTexture2D(np.ascontiguousarray(_atlas_image(images)), "R8G8B8A8Unorm",
                                         mipmap_levels=4, address_mode="edge", srgb=True)


def render_shapes(house: House, atlas: bool = False) -> list[sapien.render.RenderShapeTriangleMesh]:
    """SAPIEN render shapes of the house: one per material group, or with ``atlas`` the single
    shape of :func:`atlas_shape`."""
    if atlas:
        return [atlas_shape(house)]
    shapes = []
    for key, mesh in house_mesh_groups(house).items():
        shapes.append(sapien.render.RenderShapeTriangleMesh(
            mesh.vertices, mesh.faces, mesh.normals, mesh.uvs, render_material(key)))
    return shapes


def light_positions(house: House) -> list[tuple[tuple[float, float, float], tuple[float, float, float]]]:
    """(position, colour) of the point light at each room's ceiling."""
    out = []
    for room in house.rooms:
        cx, cy = room.center
        x0, y0, x1, y1 = room.bounds
        power = room.light_intensity * (x1 - x0) * (y1 - y0) / 3.0
        out.append(((cx, cy, house.config.wall_height - 0.2), (power, power * 0.95, power * 0.88)))
    return out


def build_house_actor(scene, house: House, scene_idx: int | None, name: str, atlas: bool = False):
    """Build a house as one static ManiSkill actor (in sub-scene ``scene_idx``) plus its lights."""
    builder = scene.create_actor_builder()
    for shape in render_shapes(house, atlas):
        builder._procedural_shapes.append(shape)  # ManiSkill's hook for procedural render meshes
    if scene_idx is not None:
        builder.set_scene_idxs([scene_idx])
    builder.initial_pose = sapien.Pose()
    actor = builder.build_static(name=name)
    idxs = None if scene_idx is None else [scene_idx]
    for pos, color in light_positions(house):
        scene.add_point_light(pos, color, scene_idxs=idxs)
    return actor


def add_house_to_sapien_scene(scene: sapien.Scene, house: House, atlas: bool = False) -> sapien.Entity:
    """Add a house to a plain ``sapien.Scene`` (used by the raw-SAPIEN benchmark)."""
    entity = sapien.Entity()
    comp = sapien.render.RenderBodyComponent()
    for shape in render_shapes(house, atlas):
        comp.attach(shape)
    entity.add_component(comp)
    scene.add_entity(entity)
    scene.set_ambient_light(list(house.ambient))
    for pos, color in light_positions(house):
        scene.add_point_light(pos, color)
    return entity
