"""Camera shaders: which SAPIEN shader pack renders the agent's RGB observation.

Two packs are available, both giving ``(H, W, 3)`` uint8 RGB:

- ``"lambert"`` (the default): crl-bench's own one-pass pack (``assets/shaders/lambert``): the
  albedo texture lit by the house's ambient and point lights with a Lambertian term, gamma 2.2,
  one colour output. It drops what SAPIEN's ``minimal`` pack adds on top of that (a specular
  GGX term, image-based lighting, a position/segmentation target and a second, compositing pass),
  which the houses' rough, low-specular, dielectric materials barely show: the two packs differ
  by a few levels in 255 at most (``tests/scenes/test_shading.py``). It also reads a house drawn
  as one mesh over a texture atlas (:func:`draws_atlas`), one draw call per frame instead of one
  per material group. On the CPU renderer it is 2-3x faster (BENCHMARKS.md).
- ``"minimal"``: ManiSkill's default camera pack (the renderer of crl-bench before the ``lambert``
  pack; results in ``baselines/`` made before it say so).

SAPIEN's shader directory and picture formats are process-global settings read when a camera is
created; :func:`use_shader` sets both, and ManiSkill cameras do it through :func:`shader_config`.
"""

from __future__ import annotations

from pathlib import Path

SHADER_ROOT = Path(__file__).resolve().parents[2] / "assets" / "shaders"
SHADERS = ("lambert", "minimal")
"""The camera shader packs an env can render with (``gym.make(..., shader=...)``)."""
DEFAULT_SHADER = "lambert"
COLOR_FORMAT = "r8g8b8a8unorm"
"""Picture format of the Color target: uint8 RGBA, what an RGB observation needs."""


def draws_atlas(name: str) -> bool:
    """Whether pack ``name`` reads a house drawn as one mesh over a texture atlas
    (:func:`crl_bench.scenes.build.atlas_shape`: one draw call instead of one per material group)."""
    return check_shader(name) == "lambert"


def check_shader(name: str) -> str:
    """``name`` if it is a known shader pack; otherwise a ValueError listing the valid ones."""
    if name not in SHADERS:
        raise ValueError(f"unknown shader {name!r}; valid shaders: {', '.join(SHADERS)}")
    return name


def shader_dir(name: str) -> str:
    """What SAPIEN's ``set_camera_shader_dir`` takes for a pack: a built-in name or a directory."""
    check_shader(name)
    if name == "minimal":
        return "minimal"
    path = SHADER_ROOT / name
    if not (path / "gbuffer.frag").is_file():
        raise FileNotFoundError(f"shader pack {name!r} is missing its files under {path}")
    return str(path)


def shader_config(name: str):
    """A ManiSkill ``ShaderConfig`` for a pack, whose only texture is Color -> ``rgb`` (uint8)."""
    from mani_skill.render.shaders import PREBUILT_SHADER_CONFIGS, ShaderConfig

    if check_shader(name) == "minimal":
        return PREBUILT_SHADER_CONFIGS["minimal"]
    return ShaderConfig(shader_pack=shader_dir(name), texture_names={"Color": ["rgb"]},
                        texture_transforms={"Color": _rgb_of_color})


def _rgb_of_color(data):
    return {"rgb": data[..., :3]}


def use_shader(name: str) -> None:
    """Make cameras created from now on in this process render with pack ``name`` (uint8 Color).

    ManiSkill's own ``set_shader_pack`` sets the picture formats only for its built-in packs, so
    this is called again right before an env's cameras are made."""
    import sapien

    if check_shader(name) == "minimal":
        from mani_skill.render.shaders import set_shader_pack

        set_shader_pack(shader_config(name))
        return
    sapien.render.set_camera_shader_dir(shader_dir(name))
    sapien.render.set_picture_format("Color", COLOR_FORMAT)
