#!/usr/bin/env bash
# The prepared GPU check, for the device tool (one call, ~8 minutes):
#
#   here, once:   bash scripts/gpu_bundle.sh          # .gpu/site.tar.xz, the packages the GPU image lacks
#                 (and the Vulkan/EGL loader debs into .gl/, as the device tool's README says)
#   device run:   command="bash scripts/gpu_check.sh", carry=[".gpu", ".gl"], timeout_s=600
#
# It unpacks the bundle next to the image's torch, records the machine, then runs the GPU
# benchmarks (env steps/s against num_envs; CRL pretraining frames/s at the paper profile), each
# under its own time limit so one that hangs leaves the others' results. Everything lands in $OUT.
set -uo pipefail
cd "$(dirname "$0")/.."
OUT=${OUT:-runs/gpu}
mkdir -p "$OUT"
if compgen -G ".gl/*.deb" > /dev/null; then
    for f in .gl/*.deb; do dpkg -x "$f" /; done
    ldconfig
fi
icd=/usr/local/nvidia/share/vulkan/icd.d/nvidia_icd.json
if [ -f "$icd" ]; then
    export VK_DRIVER_FILES=$icd __EGL_VENDOR_LIBRARY_FILENAMES=/usr/local/nvidia/share/glvnd/egl_vendor.d/10_nvidia.json
fi
site=/tmp/crl_site
mkdir -p "$site"
tar -xJf .gpu/site.tar.xz -C "$site"
export PYTHONPATH="$site:$PWD"
{
    nvidia-smi
    python3 -c "import sys, torch, sapien, mani_skill; print(sys.version); print('torch', torch.__version__, torch.cuda.is_available()); print('sapien', sapien.__version__, 'mani_skill', mani_skill.__version__)"
    python3 -m crl_bench.cli doctor
} > "$OUT/machine.txt" 2>&1
timeout 240 python3 benchmarks/scale_speed.py --backend gpu --num-envs 1 16 64 256 1024 --size 128 \
    --json "$OUT/gpu_scale.json" > "$OUT/gpu_scale.log" 2>&1
echo "scale_speed rc $?" >> "$OUT/machine.txt"
timeout 240 python3 benchmarks/pretrain_speed.py --profile paper --encoders resnet50_gn --backend gpu \
    --num-envs 256 --device cuda --updates 4 --json "$OUT/pretrain_gpu.json" > "$OUT/pretrain_gpu.log" 2>&1
echo "pretrain_speed rc $?" >> "$OUT/machine.txt"
tail -n 5 "$OUT"/*.log
