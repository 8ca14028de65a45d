"""Rendering and installation checks: ``crl-bench doctor`` and the check every env runs first.

SAPIEN renders on CPU-only machines through Mesa's lavapipe Vulkan driver, which must be
Mesa >= 24.3 (SAPIEN needs ``VK_KHR_external_semaphore_fd``). Debian 12 ships 22.3; the
project's ``scripts/setup.sh`` installs 25.x from ``bookworm-backports``.
"""

from __future__ import annotations

import platform
import subprocess
import sys
from functools import lru_cache

FIX = (
    "SAPIEN could not find a Vulkan rendering device. On a CPU-only machine install Mesa's lavapipe "
    ">= 24.3: run `bash scripts/setup.sh` (Debian 12: `apt-get install -t bookworm-backports "
    "mesa-vulkan-drivers libvulkan1`; Debian 13+: `apt-get install mesa-vulkan-drivers libvulkan1`), "
    "then check with `crl-bench doctor`."
)


class RenderingUnavailableError(RuntimeError):
    """No usable rendering device; the message names the fix."""


@lru_cache(maxsize=1)
def check_rendering() -> str:
    """Render one tiny frame with SAPIEN; return the device summary or raise with the fix."""
    import sapien

    try:
        scene = sapien.Scene()
        cam = scene.add_camera("probe", 4, 4, 1.0, 0.01, 10.0)
        scene.update_render()
        cam.take_picture()
        cam.get_picture("Color")
    except RuntimeError as e:
        raise RenderingUnavailableError(f"{FIX}\n(original error: {e})") from e
    try:
        return str(sapien.render.get_device_summary()).strip()
    except Exception:  # older SAPIEN without the summary
        return "rendering ok"


_PROBE = (
    "import sapien\n"
    "s = sapien.Scene(); c = s.add_camera('probe', 4, 4, 1.0, 0.01, 10.0)\n"
    "s.update_render(); c.take_picture(); c.get_picture('Color')\n"
    "print(sapien.render.get_device_summary())\n"
)


def probe_rendering_in_subprocess(timeout: float = 300.0) -> tuple[bool, str]:
    """Render one tiny frame in a child process: (ok, device summary or the error).

    A child process, because SAPIEN can crash (not just raise) after a failed Vulkan start-up.
    """
    try:
        out = subprocess.run([sys.executable, "-c", _PROBE], capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        return False, f"the render probe did not finish in {timeout:.0f} s"
    if out.returncode == 0:
        return True, out.stdout.strip()
    lines = [ln for ln in (out.stderr or "").strip().splitlines() if ln.strip()]
    return False, lines[-1] if lines else f"the render probe exited with status {out.returncode}"


def mesa_version() -> str:
    """Installed Debian package version of mesa-vulkan-drivers, or 'unknown'."""
    try:
        out = subprocess.run(["dpkg-query", "-W", "-f=${Version}", "mesa-vulkan-drivers"],
                             capture_output=True, text=True, timeout=10)
        return out.stdout.strip() or "not installed"
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def report() -> tuple[str, bool]:
    """The doctor's report text and whether everything needed works."""
    import gymnasium
    import mani_skill
    import numpy
    import sapien
    import torch

    import crl_bench

    lines = [
        f"crl-bench   {crl_bench.__version__}",
        f"python      {platform.python_version()} ({platform.platform()})",
        f"torch       {torch.__version__} (cuda available: {torch.cuda.is_available()}, "
        f"threads: {torch.get_num_threads()})",
        f"sapien      {sapien.__version__}",
        f"mani_skill  {mani_skill.__version__}",
        f"gymnasium   {gymnasium.__version__}",
        f"numpy       {numpy.__version__}",
        f"mesa-vulkan-drivers {mesa_version()}",
    ]
    ok, detail = probe_rendering_in_subprocess()
    if ok:
        lines.append("renderer    OK\n" + "\n".join("  " + s for s in detail.splitlines()))
    else:
        lines.append(f"renderer    FAILED\n  {FIX}\n  (original error: {detail})")
    return "\n".join(lines), ok
