"""A missing renderer gives an error that names the fix (simulated with a Vulkan ICD that does not exist)."""

from __future__ import annotations

import os
import subprocess
import sys

NO_VULKAN = {**os.environ, "VK_ICD_FILENAMES": "/nonexistent/icd.json", "VK_DRIVER_FILES": "/nonexistent/icd.json"}


def test_doctor_reports_ok_here():
    out = subprocess.run([sys.executable, "-m", "crl_bench.cli", "doctor"], capture_output=True, text=True,
                         timeout=300)
    assert out.returncode == 0, out.stdout + out.stderr
    assert "renderer    OK" in out.stdout


def test_doctor_names_the_fix_without_a_renderer():
    out = subprocess.run([sys.executable, "-m", "crl_bench.cli", "doctor"], capture_output=True, text=True,
                         env=NO_VULKAN, timeout=300)
    assert out.returncode == 1  # the probe runs in a child process, so SAPIEN's crash cannot take the doctor down
    assert "renderer    FAILED" in out.stdout and "bookworm-backports" in out.stdout


def test_env_without_a_renderer_raises_the_named_error():
    code = ("import gymnasium as gym, crl_bench.tasks\n"
            "from crl_bench.doctor import RenderingUnavailableError\n"
            "try:\n    gym.make('CRL-PointNav-v0', split='val')\n"
            "except RenderingUnavailableError as e:\n    print('NAMED', e)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=NO_VULKAN, timeout=300)
    assert "NAMED" in out.stdout and "mesa-vulkan-drivers" in out.stdout, out.stdout + out.stderr
