"""``crl-bench pretrain``: run a pretraining method and write its encoder checkpoint.

A run directory holds ``config.json``, ``metrics.csv`` (one row per update: frames, frames/s,
reward, losses, tiles explored per finished episode, ...), ``checkpoint/state.safetensors``
(atomic, every ``checkpoint_every`` updates; ``--resume`` continues from it) and, when the run
finishes, ``encoder/encoder.safetensors`` + ``encoder/manifest.json`` (the common format every
downstream task loads). ``--resume`` of a run that finished with the same config leaves it as it is.
"""

from __future__ import annotations

import os
from pathlib import Path

import torch

from crl_bench.checkpoint import CheckpointError, load_encoder, save_encoder
from crl_bench.methods import method_class
from crl_bench.models.encoders import make_encoder
from crl_bench.models.policy import ActorCritic
from crl_bench.profiles import PretrainConfig
from crl_bench.registry import task_info
from crl_bench.rl import distributed
from crl_bench.rl.pretraining import pretraining_trainer
from crl_bench.rl.trainer import resolve_device

"""The goal observation each task's policy consumes."""


def set_learner_threads() -> None:
    """Torch threads for the learning process: the env workers and lavapipe get the other cores.
    ``OMP_NUM_THREADS`` in the environment wins (e.g. 1 per run when two runs share two cores:
    spinning OpenMP threads of two learners on two cores slowed both 4-10x)."""
    if os.environ.get("OMP_NUM_THREADS"):
        torch.set_num_threads(max(1, int(os.environ["OMP_NUM_THREADS"])))
    elif not torch.cuda.is_available():
        torch.set_num_threads(max(1, min(2, (os.cpu_count() or 2))))


def run_pretraining(cfg: PretrainConfig, out: Path, resume: bool = False, weights: str | None = None,
                    progress: bool = True, stop_after: int | None = None) -> dict:
    """Pretrain ``cfg.method``; returns a summary (``encoder_dir`` set once the run finished)."""
    from crl_bench.envs.vector import make_vector_env

    out = Path(out)
    dctx = distributed.init_from_environment(cfg.device)
    device = resolve_device(cfg.device)
    torch.manual_seed(cfg.seed)
    set_learner_threads()
    cls = method_class(cfg.method)
    if cls.kind == "weights":
        method = cls(cfg, device, weights=weights)
        return _export(method, cfg, out, frames=0)
    done = _finished(cfg, out) if resume else None
    if done is not None:  # resuming a run that finished: its encoder stays as it is
        return done
    method = cls(cfg, device)
    task = getattr(cls, "task", cfg.task)
    split = "train" if cls.kind == "downstream" else cfg.split
    info = task_info(task)
    envs = make_vector_env(task, cfg.num_envs, seed=distributed.worker_seed(cfg.seed), split=split,
                           **cfg.vector_kwargs(), **cfg.env_kwargs(info.has_goal))
    try:
        policy = None
        if cls.uses_policy:
            enc_name = cfg.encoder if cls.kind == "downstream" else cfg.policy_encoder
            goal = "gps_compass" if cfg.gps_compass and not info.has_goal else info.goal_key
            policy = ActorCritic(make_encoder(enc_name, cfg.image_size), goal, hidden_size=cfg.hidden_size).to(device)
            if cls.kind == "downstream":
                method.policy = policy
        trainer = pretraining_trainer(cfg, envs, policy, method, out, intrinsic=cls.kind == "explore", device=device)
        summary = trainer.train(resume=resume, progress=progress, stop_after=stop_after)
    finally:
        envs.close()
    if summary["finished"]:
        if dctx.is_main:
            summary.update(_export(method, cfg, out, frames=summary["frames"]))
        distributed.barrier()
        summary.setdefault("encoder_dir", str(out / "encoder"))
    return summary


def _finished(cfg: PretrainConfig, out: Path) -> dict | None:
    """The summary of a run of ``cfg`` in ``out`` that finished (its encoder exported whole), else None."""
    import json
    from dataclasses import asdict

    if not (out / "encoder" / "manifest.json").is_file():
        return None
    try:
        _, manifest = load_encoder(out / "encoder")
    except CheckpointError:  # an export the kill interrupted (or damaged): export it again
        return None
    if manifest.get("config") != json.loads(json.dumps(asdict(cfg), default=str)):
        return None
    return {"frames": manifest["frames_seen"], "finished": True, "encoder_dir": str(out / "encoder")}


def _export(method, cfg: PretrainConfig, out: Path, frames: int) -> dict:
    from dataclasses import asdict

    enc_dir = out / "encoder"
    encoder = method.export_encoder().cpu().eval()
    save_encoder(enc_dir, encoder, {"method": cfg.method, "config": asdict(cfg), "frames_seen": int(frames)})
    # the written checkpoint must load back into an encoder with identical outputs
    loaded, _ = load_encoder(enc_dir)
    probe = torch.rand(2, 3, cfg.image_size, cfg.image_size, generator=torch.Generator().manual_seed(0))
    with torch.no_grad():
        if not torch.equal(encoder(probe), loaded(probe)):
            raise CheckpointError(f"{enc_dir}: the saved encoder does not reproduce the trained one's outputs")
    return {"encoder_dir": str(enc_dir), "frames": frames}
