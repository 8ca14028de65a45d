"""Smoke test of benchmarks/env_speed.py: it runs end to end with tiny settings (no speed is asserted)."""

from __future__ import annotations

import importlib.util
import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest

SCRIPT = Path(__file__).resolve().parent.parent / "benchmarks" / "env_speed.py"


@pytest.fixture(scope="module")
def env_speed():
    spec = importlib.util.spec_from_file_location("env_speed", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    sys.modules["env_speed"] = module
    spec.loader.exec_module(module)
    return module


def test_random_walk_stays_on_navigable_cells(env_speed):
    from crl_bench.scenes.house import generate_house

    grid = generate_house("val", 3).grid(env_speed.AGENT_RADIUS)
    poses = env_speed.random_walk(grid, 200, seed=0)
    assert len(poses) == 200
    cells = grid.to_cell(np.array([(x, y) for x, y, _ in poses]))
    assert grid.nav[cells[:, 0], cells[:, 1]].all()
    assert len({(round(x, 3), round(y, 3)) for x, y, _ in poses}) > 1  # it moves


def test_env_speed_runs_end_to_end(env_speed, tmp_path):
    out = tmp_path / "speed.json"
    data = env_speed.main(["--size", "32", "--steps", "10", "--warmup", "2", "--measure", "raw", "env",
                           "--json", str(out), "--quiet"], allow_reexec=False)
    assert set(data) == {"machine", "config", "results"}
    for key in ("date", "cpu", "nproc", "sapien", "mani_skill", "mesa_vulkan_drivers", "torch_threads",
                "LP_NUM_THREADS"):
        assert key in data["machine"]
    (r,) = data["results"]
    assert {"size", "raw", "env", "ratio_env_over_raw", "env_overhead_ms"} <= set(r)
    assert r["size"] == 32
    for k in ("raw", "env"):
        assert {"fps", "fps_runs", "ms_per_frame", "frames_per_run", "runs", "mean_pixel"} <= set(r[k])
        assert math.isfinite(r[k]["fps"]) and r[k]["fps"] > 0
        assert r[k]["frames_per_run"] == 10
        assert r[k]["mean_pixel"] > 0  # something was rendered
    assert r["raw"]["shader_pack"] == r["shader"] == "lambert"  # the default shader
    assert r["env"]["rgb_shape"] == [1, 32, 32, 3]
    # the raw loop replayed the env's camera poses: its last frame is the env's last observation
    # the same picture: equal uint8 pixels, whose float64 means can differ only in summation order
    assert r["raw"]["mean_pixel"] == pytest.approx(r["env"]["mean_pixel"], abs=1e-6)
    assert math.isfinite(r["ratio_env_over_raw"]) and r["ratio_env_over_raw"] > 0
    assert json.loads(out.read_text())["results"][0]["size"] == 32
    report = env_speed.format_report(data)
    assert "| size | shader | raw SAPIEN frames/s | env steps/s | env/raw |" in report
    assert "| 32 | lambert |" in report


def test_miniworld_side_by_side(env_speed):
    data = env_speed.main(["--size", "32", "--steps", "10", "--warmup", "2", "--measure", "env", "miniworld",
                           "--shader", "lambert", "minimal", "--quiet"], allow_reexec=False)
    r, r2 = data["results"]  # one row per shader; MiniWorld measured once per size, with the first
    assert (r["shader"], r2["shader"]) == ("lambert", "minimal") and "miniworld" not in r2
    mw = r["miniworld"]
    assert mw["rgb_shape"] == [32, 32, 3] and mw["mean_pixel"] > 0 and mw["fps"] > 0
    assert r["ratio_env_over_miniworld"] == pytest.approx(r["env"]["fps"] / mw["fps"])
    report = env_speed.format_report(data)
    assert "| MiniWorld steps/s | env/MiniWorld |" in report
    row = next(ln for ln in report.splitlines() if ln.startswith("| 32 | minimal |"))
    assert f"| {r2['env']['fps'] / mw['fps']:.2f} |" in row  # the minimal row is compared with the same MiniWorld


def test_pretrain_speed_runs_end_to_end(tmp_path):
    spec = importlib.util.spec_from_file_location("pretrain_speed", SCRIPT.with_name("pretrain_speed.py"))
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    data = module.main(["--encoders", "small_cnn", "--updates", "2", "--profile", "smoke",
                        "--json", str(tmp_path / "p.json")])
    (r,) = data["results"]
    assert r["encoder"] == "small_cnn" and r["updates"] == 2
    assert r["median_fps"] > 0 and r["peak_rss_learner_mib"] > 100 and r["peak_rss_env_worker_mib"] > 100
    assert 0 < r["median_render_s"] <= r["median_env_s"]  # the workers' render time is part of stepping
    assert "| small_cnn |" in module.format_report(data)


def test_scale_speed_cpu_backend():
    spec = importlib.util.spec_from_file_location("scale_speed", SCRIPT.with_name("scale_speed.py"))
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    data = module.main(["--backend", "cpu", "--num-envs", "1", "2", "--size", "32", "--steps", "5", "--warmup", "1"])
    assert [r["num_envs"] for r in data["results"]] == [1, 2]
    for r in data["results"]:
        assert r["steps_per_s"] > 0 and r["rgb_shape"] == [r["num_envs"], 32, 32, 3] and r["mean_pixel"] > 0
    assert data["results"][1]["distinct_first_frames"] == 2  # two workers, two different houses / poses
    assert "| 2 |" in module.format_report(data)


def test_turnover_speed_runs_end_to_end(tmp_path):
    spec = importlib.util.spec_from_file_location("turnover_speed", SCRIPT.parent / "turnover_speed.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    out = tmp_path / "turnover.json"
    data = module.main(["--tasks", "imagenav", "--steps", "3", "--hidden", "8", "--rollout", "6", "2",
                        "--repeats", "1", "--json", str(out)])
    (env,) = data["env"]
    assert env["task"] == "imagenav" and env["renders_per_reset"] >= 2  # the goal image and the first frame
    assert all(math.isfinite(env[k]) and env[k] > 0 for k in ("stop_reset_ms", "move_step_ms", "field_full_ms"))
    assert [r["starts"] for r in data["lstm"]] == ["every step", "3 episodes", "none"]
    assert all(r["packed"] > 0 and r["stretch loop"] > 0 for r in data["lstm"])
    assert json.loads(out.read_text())["lstm"][0]["hidden"] == 8


def test_step_breakdown_adds_up_and_groups_a_known_profile(tmp_path):
    """benchmarks/step_breakdown.py: the parts of a step sum to the step, the CPU per thread is read,
    and a profile whose answer is known is grouped by the innermost part of each stack."""
    spec = importlib.util.spec_from_file_location("step_breakdown", SCRIPT.with_name("step_breakdown.py"))
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    row = module.measure(size=32, steps=20, warmup=2, split="val", index=3, seed=0)
    parts = row["render_ms_per_step"] + row["coverage_ms_per_step"] + row["other_ms_per_step"]
    assert parts == pytest.approx(row["step_ms"], rel=1e-6) and row["coverage_ms_per_step"] > 0
    assert row["thread_cpu_s"] and 0 < row["renders"] <= 20
    site = module._sapien_call_sites()[".get_picture("][0]
    raw = tmp_path / "p.txt"
    raw.write_text(f"main (x.py:1);_loop (b.py:2);step (mani_skill/envs/sapien_env.py:9);"
                   f"render_rgb (crl_bench/envs/camera.py:84);get_picture (mani_skill/utils/structs/{site[:-1]}) 3\n"
                   "main (x.py:1);_loop (b.py:2);update (crl_bench/envs/coverage.py:160) 1\n"
                   "main (x.py:1);make (gymnasium/envs/registration.py:1) 5\n")
    shares = module.group_profile(raw)
    assert shares["samples"] == 4  # the start-up stack is not the stepping loop's
    assert shares["SAPIEN get_picture (wait for this frame, readback to host)"] == 0.75
    assert shares["crl-bench coverage metrics (tiles, swept cells, seen floor)"] == 0.25
