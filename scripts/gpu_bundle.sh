#!/usr/bin/env bash
# Build .gpu/site.tar.xz: the Python packages the GPU machine lacks, for its Python 3.12, trimmed to
# fit the device tool's 64 MiB working-tree limit (with the repo itself, ~10 MB). Run it here (it
# needs the package registry), then on the device machine `bash scripts/gpu_check.sh` unpacks it.
#
# Trimmed: mani_skill's bundled robots, environment maps and demo scene (~200 MB crl-bench never loads),
# sapien's stereo-sensor patterns, C++ headers, macOS libraries and the CUDA denoiser device
# (ray tracing only). Not carried: what the machine's image already holds (torch, numpy, scipy,
# opencv-python-headless, huggingface_hub, matplotlib, h5py, ... see the device tool's KINDS.md).
set -euo pipefail
cd "$(dirname "$0")/.."
out=.gpu
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
pkgs=(sapien==3.0.3 mani-skill==3.0.1 gymnasium farama-notifications tyro docstring-parser shtab typeguard
      dacite defusedxml transforms3d trimesh pytorch_kinematics arm-pytorch-utilities pytorch-seed
      importlib_resources pyperclip ipython decorator jedi parso matplotlib-inline pexpect ptyprocess
      prompt_toolkit wcwidth stack_data asttokens executing pure_eval traitlets ipython-pygments-lexers)
python3 -m pip download -q --no-deps --only-binary=:all: --python-version 3.12 \
    --platform manylinux_2_28_x86_64 --platform manylinux_2_17_x86_64 --platform manylinux2014_x86_64 \
    -d "$work/wheels" "${pkgs[@]}"
mkdir -p "$work/site"
for w in "$work"/wheels/*.whl; do
    python3 -m zipfile -e "$w" "$work/site"
done
# mani_skill reads assets/partnet_mobility/meta/*.json when it is imported: keep the small folders
rm -rf "$work/site/mani_skill/assets/robots" "$work/site/mani_skill/assets/environment_maps" \
       "$work/site/mani_skill/assets/"*.glb "$work/site/sapien/sensor/assets" "$work/site/sapien/include" \
       "$work/site/sapien/vulkan_library/"*.dylib "$work/site/sapien/oidn_library/"*device_cuda*
mkdir -p "$out"
tar -C "$work/site" -cf - . | xz -6 -T1 > "$out/site.tar.xz"
echo "wrote $out/site.tar.xz ($(du -h "$out/site.tar.xz" | cut -f1)); carry it with: carry=[\".gpu\"]"
