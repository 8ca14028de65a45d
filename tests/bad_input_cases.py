"""The bad inputs of ``docs/bad_inputs.md``: each case makes one bad input and returns the error a
user gets (type and message). ``tests/test_bad_inputs.py`` checks each message names the problem;
``python tests/bad_input_cases.py`` rewrites the table from what the cases actually print."""

from __future__ import annotations

import contextlib
import io
import json
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "bad_inputs.md"
_ENVS: dict = {}


def _env(task="CRL-PointNav-v0", **kw):
    import crl_bench.tasks  # noqa: F401

    key = (task, tuple(sorted(kw.items())))
    if key not in _ENVS:
        _ENVS[key] = gym.make(task, split="val", image_size=32, **kw)
        _ENVS[key].reset(seed=0)
    return _ENVS[key]


def _cli(*argv) -> str:
    """The error ``crl-bench ARGV`` prints (exit code 2 expected)."""
    from crl_bench.cli import main

    err, out = io.StringIO(), io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out):
        try:
            rc = main(list(argv))
        except SystemExit as e:  # tyro's own parse errors
            rc = e.code
    if rc != 2:
        raise AssertionError(f"crl-bench {' '.join(argv)} exited {rc}, not 2")
    return " ".join((err.getvalue() + out.getvalue()).split())


def _encoder(tmp: Path, size=48, **manifest_changes) -> Path:
    from crl_bench.checkpoint import save_encoder
    from crl_bench.models.encoders import make_encoder

    d = tmp / f"enc{len(list(tmp.iterdir()))}"
    save_encoder(d, make_encoder("small_cnn", size), {"method": "test"})
    if manifest_changes:
        m = json.loads((d / "manifest.json").read_text())
        m.update(manifest_changes)
        (d / "manifest.json").write_text(json.dumps(m))
    return d


def _load(d):
    from crl_bench.checkpoint import load_encoder

    load_encoder(d)


def _nan(tmp):
    from safetensors.torch import load_file, save_file

    d = _encoder(tmp, encoder_sha256=None)
    t = load_file(d / "encoder.safetensors")
    next(v for v in t.values() if v.is_floating_point() and v.ndim > 1).fill_(float("nan"))
    save_file(t, d / "encoder.safetensors")
    _load(d)


def _pickle(tmp):
    d = _encoder(tmp)
    torch.save({"w": torch.ones(2)}, d / "encoder.safetensors")
    _load(d)


def _episodes(tmp, edit):
    """A hand-edited copy of the PointNav val episode set, loaded by a fresh env."""
    import crl_bench.envs.episodes as E

    data = json.loads(E.episode_file("pointnav", "val").read_text())
    edit(data["episodes"][0])
    (tmp / "pointnav").mkdir(exist_ok=True)
    (tmp / "pointnav" / "val.json").write_text(json.dumps(data))
    old, E.TASKS_DIR = E.TASKS_DIR, tmp
    try:
        env = gym.make("CRL-PointNav-v0", split="val", image_size=32)
        try:
            env.reset(options={"episode_index": 0})
        finally:
            env.close()
    finally:
        E.TASKS_DIR = old


def _resume(tmp, **changes):
    from crl_bench.pretrain import run_pretraining
    from crl_bench.profiles import get_profile

    run_pretraining(get_profile("smoke", method="random"), tmp / "run", progress=False, stop_after=2)  # a checkpoint
    run_pretraining(get_profile("smoke", **{"method": "random", **changes}), tmp / "run", resume=True,
                    progress=False)


def _out_is_file(tmp):
    from crl_bench.pretrain import run_pretraining
    from crl_bench.profiles import get_profile

    (tmp / "file").write_text("x")
    run_pretraining(get_profile("smoke", method="random"), tmp / "file", progress=False)


def _empty_folder(tmp):
    from crl_bench.probes.imagefolder import load_image_folder

    (tmp / "photos" / "a").mkdir(parents=True)
    (tmp / "photos" / "b").mkdir()
    load_image_folder(tmp / "photos", 32)


def _image_size_mismatch(tmp):
    from crl_bench.harness.downstream import build_policy
    from crl_bench.profiles import get_downstream_profile

    build_policy(get_downstream_profile("smoke", "pointnav", image_size=64), _encoder(tmp, size=48))


CASES = [
    # (what the user did, how the case makes it (tmp dir -> raises, or returns a CLI message), expected fragment)
    ("unknown task", lambda t: _cli("evaluate", "--task", "nope"), "unknown task 'nope'; valid tasks"),
    ("unknown method", lambda t: _cli("pretrain", "--method", "nope"), "unknown method"),
    ("unknown split", lambda t: gym.make("CRL-PointNav-v0", split="nope"), "unknown split 'nope'; valid splits"),
    ("unknown profile", lambda t: __import__("crl_bench.profiles").profiles.get_profile("nope"),
     "unknown profile 'nope'; valid profiles"),
    ("unknown profile on the command line", lambda t: _cli("run", "--profile", "huge"), "huge"),
    ("unknown encoder architecture", lambda t: __import__("crl_bench.models.encoders").models.encoders.make_encoder(
        "vit_h", 64), "vit_h"),
    ("unknown suite (leaderboard)", lambda t: _cli("leaderboard", "show", "--suite", "nope"), "unknown suite"),
    ("action out of range", lambda t: _env().step(9), "actions must be integers in [0, 5]"),
    ("float action", lambda t: _env().step(1.5), "actions must be integers"),
    ("bool action", lambda t: _env().step(np.array([True])), "actions must be integers"),
    ("two actions for a single env", lambda t: _env().step([1, 2]), "expected 1 action(s)"),
    ("num_envs > 1 on physx_cpu", lambda t: gym.make("CRL-PointNav-v0", num_envs=2, sim_backend="physx_cpu"),
     "needs the GPU backend"),
    ("episode index out of range", lambda t: _env().reset(options={"episode_index": 10**6}), "out of range"),
    ("episode_index with random episodes", lambda t: _env(episodes="random").reset(options={"episode_index": 0}),
     "episode_index needs episodes='fixed'"),
    ("episode file: unknown key", lambda t: _episodes(t, lambda e: e.update(colour="red")), "episode 0 is malformed"),
    ("episode file: missing field", lambda t: _episodes(t, lambda e: e.pop("start_heading")), "episode 0 is malformed"),
    ("episode file: unreachable goal", lambda t: _episodes(t, lambda e: e["goal"].update(position=[0.01, 0.01])),
     "is unreachable from its start"),
    ("image size out of range", lambda t: gym.make("CRL-PointNav-v0", split="val", image_size=8), "image_size must be"),
    ("bad distance range", lambda t: gym.make("CRL-PointNav-v0", split="val", episodes="random",
                                              distance_range=(5.0, 1.0)), "distance_range must be"),
    ("unknown shader", lambda t: gym.make("CRL-PointNav-v0", split="val", shader="toon"), "unknown shader 'toon'"),
    ("unsupported obs_mode", lambda t: gym.make("CRL-PointNav-v0", split="val", obs_mode="pointcloud"),
     "obs_mode 'pointcloud' is not supported"),
    ("a robot", lambda t: gym.make("CRL-PointNav-v0", split="val", robot_uids="panda"), "have no robot"),
    ("NaN weights", _nan, "non-finite"),
    ("a pickle renamed .safetensors", _pickle, "corrupt safetensors"),
    ("manifest: unknown architecture", lambda t: _load(_encoder(t, architecture="vit_h")), "vit_h"),
    ("manifest: an input size the architecture cannot take", lambda t: _load(_encoder(t, input_size=8)),
     "'input_size' unusable for small_cnn"),
    ("encoder input size != the task's image size", _image_size_mismatch, "was trained on 48px images"),
    ("--resume on another method's directory", lambda t: _resume(t, method="crl"), "belongs to method 'random'"),
    ("--resume with another profile's settings", lambda t: _resume(t, image_size=48), "other settings (image_size"),
    ("output directory that is a file", _out_is_file, "is a file; give --out a directory"),
    ("missing ImageNet weights file", lambda t: _cli("pretrain", "--method", "imagenet", "--profile", "smoke",
                                                      "--weights", str(t / "none.pth"), "--out", str(t / "o")),
     "none.pth"),
    ("photo folder with no images", _empty_folder, "has 0 image(s)"),
    ("a seed that is not an integer", lambda t: _cli("pretrain", "--seed", "abc"), "abc"),
    ("a bad --set override", lambda t: _cli("pretrain", "--set", "min_steps_per_house=many"),
     "min_steps_per_house takes a int"),
    ("an invalid config value", lambda t: _cli("pretrain", "--min-steps-per-house", "-1"),
     "min_steps_per_house must be an int >= 0"),
    ("scene --export to a non-.glb path", lambda t: _cli("scene", "--export", str(t / "h.obj")), "give a .glb path"),
    ("a logged episode file that does not exist", lambda t: _cli("scene", "--episode", str(t / "none.jsonl:ep")),
     "no file"),
    ("LPIPS weights that are not there", lambda t: __import__("crl_bench.profiles").profiles.get_profile(
        "smoke", lpips_vgg_weights="v.pth", lpips_lin_weights="l.pth"), "no file 'v.pth'"),
    ("instruction following with the RL learner", lambda t: _cli("run", "--task", "instruction", "--profile", "smoke",
                                                               "--out", str(t / "run")), "use --learner bc"),
    ("an imitation control with the RL learner", lambda t: _cli("run", "--method", "blind", "--task", "objectnav",
                                                              "--profile", "smoke", "--out", str(t / "run")),
     "imitation-learning control"),
    ("scratch with the probe task", lambda t: _cli("run", "--method", "scratch", "--task", "probe", "--profile",
                                                   "smoke", "--out", str(t / "run")), "name a pretraining method"),
]
"""Running without the renderer is tested in ``tests/test_doctor.py`` (it needs a fresh process)."""


def message_of(fn, tmp: Path) -> str:
    """The error a case raises (or prints, for CLI cases): ``Type: message``."""
    try:
        out = fn(tmp)
    except Exception as e:  # noqa: BLE001 - the case's error is the result
        return f"{type(e).__name__}: {' '.join(str(e).split())}"
    if isinstance(out, str):
        return f"exit 2: {out}"
    raise AssertionError("the bad input was accepted")


def write_doc() -> None:
    import tempfile

    lines = ["# Bad inputs and the errors they get", "",
             "Each row is a test (`tests/test_bad_inputs.py`, cases in `tests/bad_input_cases.py`); the messages",
             "are what the code printed when this table was written (`python tests/bad_input_cases.py`).",
             "Running without the renderer: `tests/test_doctor.py` (a `RenderingUnavailableError` naming",
             "`mesa-vulkan-drivers` and `scripts/setup.sh`).", "", "| # | bad input | error |", "|---:|---|---|"]
    for n, (name, fn, _) in enumerate(CASES, 1):
        with tempfile.TemporaryDirectory() as tmp:
            msg = message_of(fn, Path(tmp)).replace(tmp, "TMP").replace("|", "\\|")
        lines.append(f"| {n} | {name} | {msg[:400]} |")
    DOC.write_text("\n".join(lines) + "\n")
    print(f"wrote {DOC} ({len(CASES)} cases)")


if __name__ == "__main__":
    sys.path.insert(0, str(ROOT / "tests"))
    write_doc()
