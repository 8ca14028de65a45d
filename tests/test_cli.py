"""The ``crl-bench`` console commands that the other tests do not drive."""

from __future__ import annotations

import json

from crl_bench.cli import main
from crl_bench.harness.downstream import eval_episode_indices
from crl_bench.profiles import get_downstream_profile


def test_evaluate_on_a_profiles_episodes(tmp_path, capsys):
    assert main(["evaluate", "--task", "pointnav", "--agent", "random", "--profile", "smoke", "--seed", "1",
                 "--out", str(tmp_path)]) == 0
    summary = json.loads((tmp_path / "summary.json").read_text())
    cfg = get_downstream_profile("smoke", "pointnav")
    assert summary["split"] == cfg.eval_split and summary["episodes"] == len(eval_episode_indices(cfg))
    records = [json.loads(line) for line in open(tmp_path / "episodes.jsonl")]
    assert all(len(r["actions"]) <= cfg.max_episode_steps for r in records)
    assert "| pointnav | random | test |" in capsys.readouterr().out


def test_explore_has_no_oracle(capsys):
    assert main(["evaluate", "--task", "explore", "--agent", "oracle"]) == 2
    assert "no oracle" in capsys.readouterr().err


def test_pretrain_under_torchrun_two_workers(tmp_path):
    """`torchrun --nproc_per_node 2 -m crl_bench.cli pretrain`: real envs in both workers, one report."""
    import csv
    import os
    import subprocess
    import sys

    env = {k: v for k, v in os.environ.items() if k not in ("RANK", "WORLD_SIZE", "LOCAL_RANK")}
    env["OMP_NUM_THREADS"] = "1"
    out = tmp_path / "run"
    proc = subprocess.run([sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node", "2",
                           "-m", "crl_bench.cli", "pretrain", "--method", "crl", "--profile", "smoke",
                           "--out", str(out)], env=env, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    assert proc.stdout.count('"finished": true') == 1  # rank 0 reports, rank 1 does not
    assert (out / "encoder" / "encoder.safetensors").is_file()
    rows = list(csv.DictReader((out / "metrics.csv").open()))
    assert [int(r["frames"]) for r in rows] == [32, 64]  # 16 steps x 1 env x 2 workers per update


def test_evaluate_writes_videos_and_scene_draws_a_logged_episode(tmp_path):
    out, videos = tmp_path / "eval", tmp_path / "videos"
    assert main(["evaluate", "--task", "objectnav", "--agent", "oracle", "--split", "val", "--episodes", "2",
                 "--out", str(out), "--video", str(videos), "--videos", "1"]) == 0
    records = [json.loads(line) for line in open(out / "episodes.jsonl")]
    mp4s = sorted(videos.glob("*.mp4"))
    assert [p.stem for p in mp4s] == [records[0]["episode_id"]] and mp4s[0].stat().st_size > 1000
    import imageio.v2 as imageio

    frames = imageio.mimread(mp4s[0], memtest=False)
    assert len(frames) == records[0]["steps"] + 1  # the start, then one frame per step
    scene_dir = tmp_path / "scene"
    spec = f"{out / 'episodes.jsonl'}:{records[0]['episode_id']}"
    assert main(["scene", "--episode", spec, "--out", str(scene_dir), "--export", str(tmp_path / "h.glb")]) == 0
    assert (scene_dir / "topdown.png").stat().st_size > 0
    import trimesh

    house = trimesh.load(tmp_path / "h.glb")
    assert len(house.geometry) > 10 and house.bounds[1][1] > 2.0  # y-up: walls reach up
    assert main(["scene", "--episode", f"{out / 'episodes.jsonl'}:nope", "--out", str(scene_dir)]) == 2
    assert main(["scene", "--export", str(tmp_path / "h.obj"), "--out", str(scene_dir)]) == 2


def test_every_config_field_is_a_flag_with_its_docstring():
    import dataclasses

    from crl_bench.cli import PretrainFlags
    from crl_bench.config_flags import expand_bool_flags, field_docs
    from crl_bench.profiles import PretrainConfig

    flags = {f.name for f in dataclasses.fields(PretrainFlags)}
    assert flags == {f.name for f in dataclasses.fields(PretrainConfig)} - {"extra"}
    assert field_docs(PretrainConfig)["min_steps_per_house"].startswith("Steps an env spends in a house")
    assert expand_bool_flags(["pretrain", "--wandb", "--no-diagnostics", "--seed", "1"], {"--wandb", "--diagnostics"}) \
        == ["pretrain", "--wandb", "True", "--diagnostics", "False", "--seed", "1"]


def test_pretrain_flags_override_only_what_is_given(monkeypatch):
    import crl_bench.pretrain
    from crl_bench.profiles import get_profile

    seen = {}
    monkeypatch.setattr(crl_bench.pretrain, "run_pretraining",
                        lambda cfg, out, **kw: seen.update(cfg=cfg, out=out) or {})
    assert main(["pretrain", "--profile", "smoke", "--method", "rnd", "--min-steps-per-house", "7", "--wandb",
                 "--no-stop-ends-episode", "--set", "rep_updates=3"]) == 0
    cfg, smoke = seen["cfg"], get_profile("smoke")
    got = (cfg.method, cfg.min_steps_per_house, cfg.wandb, cfg.stop_ends_episode, cfg.rep_updates)
    assert got == ("rnd", 7, True, False, 3)
    assert cfg.replace(method="crl", min_steps_per_house=smoke.min_steps_per_house, wandb=False, stop_ends_episode=True,
                       rep_updates=smoke.rep_updates) == smoke  # nothing else moved from the profile
    assert str(seen["out"]).endswith("rnd-smoke-s0")
    assert main(["pretrain", "--method", "nope"]) == 2


def test_run_takes_pretrain_and_downstream_fields(monkeypatch):
    import crl_bench.harness.run

    seen = {}
    monkeypatch.setattr(crl_bench.harness.run, "run", lambda grid: seen.update(grid=grid) or "table")
    assert main(["run", "--profile", "smoke", "--downstream.lr", "1e-4", "--pretrain.min-steps-per-house", "3",
                 "--downstream.normalize-advantages"]) == 0
    assert seen["grid"].pretrain_overrides == {"min_steps_per_house": 3}
    assert seen["grid"].downstream_overrides == {"lr": 1e-4, "normalize_advantages": True}


def test_run_prints_reference_rows_and_what_small_objectnav_can_show(monkeypatch, capsys):
    import crl_bench.harness.run
    from crl_bench.harness.references import WHAT_IT_SHOWS

    monkeypatch.setattr(crl_bench.harness.run, "run", lambda grid: "the user's table")
    assert main(["run", "--method", "crl", "--task", "objectnav"]) == 0
    out = capsys.readouterr().out
    assert out.index("the user's table") < out.index("beside the reference rows") < out.index(WHAT_IT_SHOWS)
    assert "random agent (reference) | no policy" in out and "scratch (reference) | this run's" in out
    assert main(["run", "--method", "crl", "--task", "pointnav", "--profile", "smoke"]) == 0
    assert "reference rows" not in capsys.readouterr().out  # references are small-profile cells


def test_export_onnx_writes_a_file_the_leaderboard_accepts_with_the_same_features(tmp_path, capsys):
    import torch
    from tolerance import accumulation_atol, layer_fan_ins

    from crl_bench.checkpoint import load_encoder, save_encoder
    from crl_bench.leaderboard.validate import check
    from crl_bench.models.encoders import make_encoder

    torch.manual_seed(0)
    save_encoder(tmp_path / "enc", make_encoder("small_cnn", 64), {"method": "mine"})
    out = tmp_path / "enc.onnx"
    assert main(["export-onnx", "--encoder", str(tmp_path / "enc"), "--out", str(out)]) == 0
    assert f"submit.py check {out}" in capsys.readouterr().out
    assert check(out, input_sizes=(64,)).architecture == "onnx"
    (torch_enc, _), (onnx_enc, _) = load_encoder(tmp_path / "enc"), load_encoder(out)
    x = torch.rand(4, 3, 64, 64, generator=torch.Generator().manual_seed(1))
    with torch.no_grad():
        ref = torch_enc(x)
    atol = accumulation_atol(layer_fan_ins(torch_enc), float(ref.abs().max()))
    torch.testing.assert_close(onnx_enc(x), ref, rtol=0, atol=atol)
    assert main(["export-onnx", "--encoder", str(out), "--out", str(tmp_path / "again.onnx")]) == 2  # named error
    assert "already an ONNX file" in capsys.readouterr().err
