"""Export a house as glTF binary (``.glb``) with trimesh: open it in any viewer (Blender, a web
viewer) or load it into another simulator.

One mesh per material group (:func:`crl_bench.scenes.build.house_mesh_groups`: floors, walls,
ceiling, furniture parts), each with its procedural texture (PNG inside the file, repeating at the
texture's physical tile size). glTF is y-up in metres, so the house's z-up frame is rotated by
-90 degrees about x (house (x, y, z) -> glTF (x, z, -y)).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from crl_bench.scenes.house import House


def house_scene(house: House):
    """The house as a ``trimesh.Scene`` (y-up), one textured mesh per material."""
    import trimesh
    from PIL import Image

    from crl_bench.scenes import textures
    from crl_bench.scenes.build import house_mesh_groups

    scene = trimesh.Scene()
    for n, (key, mesh) in enumerate(sorted(house_mesh_groups(house).items(), key=lambda kv: repr(kv[0]))):
        image = Image.fromarray(textures.make_texture(key.family, key.seed, key.color))
        material = trimesh.visual.material.PBRMaterial(baseColorTexture=image, metallicFactor=0.0,
                                                       roughnessFactor=0.9, name=f"{key.family}-{n}")
        visual = trimesh.visual.TextureVisuals(uv=np.asarray(mesh.uvs, dtype=np.float64), material=material)
        geom = trimesh.Trimesh(vertices=mesh.vertices, faces=mesh.faces, vertex_normals=mesh.normals,
                               visual=visual, process=False)
        scene.add_geometry(geom, node_name=f"{key.family}-{n}", geom_name=f"{key.family}-{n}")
    scene.apply_transform(trimesh.transformations.rotation_matrix(-np.pi / 2, [1, 0, 0]))
    return scene


def export_glb(house: House, path) -> Path:
    """Write the house to ``path`` (``.glb``), atomically; returns the path."""
    path = Path(path)
    if path.suffix.lower() != ".glb":
        raise ValueError(f"--export writes glTF binary: give a .glb path, got {str(path)!r}")
    path.parent.mkdir(parents=True, exist_ok=True)
    data = house_scene(house).export(file_type="glb")
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_bytes(data)
    os.replace(tmp, path)
    return path
