"""Downstream cells: a frozen encoder, a PPO-LSTM agent per seed, evaluation on fixed episodes.

A cell is ``(method, task, seed)``. Its directory ``<out>/<method>/<task>/seed<k>/`` holds the
training run (``metrics.csv``, checkpoint), ``policy.safetensors``, ``episodes.jsonl`` (one record
per evaluated episode) and ``cell.json`` (its metrics); a cell whose ``cell.json`` exists is finished and
is skipped by sweeps, so a killed sweep picks up where it stopped.
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict
from pathlib import Path

import torch

from crl_bench.checkpoint import CheckpointError, load_encoder, load_state, save_state
from crl_bench.envs.episodes import load_episodes
from crl_bench.files import atomic_write_bytes, load_json
from crl_bench.harness.evaluate import evaluate, make_eval_env, redo_fix, summarize, write_records
from crl_bench.models.encoders import make_encoder
from crl_bench.models.policy import GOAL_KEYS, ActorCritic
from crl_bench.pretrain import set_learner_threads
from crl_bench.profiles import DownstreamConfig
from crl_bench.registry import task_class, task_names
from crl_bench.rl import distributed
from crl_bench.rl.trainer import PPOTrainer, resolve_device


def downstream_tasks() -> tuple[str, ...]:
    """Tasks a downstream PPO agent is trained and evaluated on: every registered task whose goal
    observation :class:`ActorCritic` takes (one without a goal, ``explore``, trains on its coverage
    reward and reports coverage; InstructionNav's instruction needs an imitation learner, ``--learner bc``)."""
    return tuple(t for t in task_names() if task_class(t).GOAL_KEY in (None, *GOAL_KEYS))


class PolicyAgent:
    """Habitat's agent interface over a trained :class:`ActorCritic` (one env).

    Sampling uses a generator seeded by ``seed`` and reset with every episode's index in the
    evaluation order, so the same checkpoint on the same episodes gives the same numbers.
    """

    def __init__(self, policy: ActorCritic, seed: int = 0):
        self.policy = policy.eval()
        self.device = next(policy.parameters()).device
        self.seed = seed
        self.episode = 0

    def reset(self) -> None:
        self.state = self.policy.initial_state(1)
        self.prev = torch.zeros(1, dtype=torch.long, device=self.device)
        self.start = torch.ones(1, dtype=torch.bool, device=self.device)
        torch.manual_seed(self.seed * 100_003 + self.episode)
        self.episode += 1

    @torch.no_grad()
    def act(self, observations: dict) -> int:
        obs = {k: torch.as_tensor(v, device=self.device)[None] for k, v in observations.items()}
        action, _, _, self.state = self.policy.act(obs, self.state, self.prev, self.start)
        self.prev = action
        self.start = torch.zeros_like(self.start)
        return int(action[0])


def build_policy(cfg: DownstreamConfig, encoder_dir: Path | None) -> ActorCritic:
    """The downstream actor-critic: a loaded (frozen) encoder, or a fresh one for ``scratch``."""
    if cfg.method == "scratch":
        encoder = make_encoder(cfg.encoder, cfg.image_size)
        freeze = False
    else:
        try:
            encoder, manifest = load_encoder(encoder_dir)
        except CheckpointError as e:  # the fix: crl-bench run exports its own encoders again from the checkpoint
            raise CheckpointError(f"{e}; replace the encoder {encoder_dir} (one crl-bench run pretrained: delete the "
                                  "directory and run the same command again to export it anew)") from None
        if manifest["input_size"] != cfg.image_size:
            raise CheckpointError(
                f"encoder {encoder_dir} was trained on {manifest['input_size']}px images but task "
                f"{cfg.task} runs at {cfg.image_size}px: pretrain with the same profile or pass --image-size")
        freeze = cfg.freeze_encoder
    return ActorCritic(encoder, task_class(cfg.task).GOAL_KEY, hidden_size=cfg.hidden_size, freeze_encoder=freeze,
                       stop_logit_init=cfg.stop_logit_init, visual_input=cfg.visual_input)


def eval_episode_indices(cfg: DownstreamConfig) -> list[int]:
    """Indices of the fixed evaluation episodes of a cell (deterministic)."""
    eps = load_episodes(task_class(cfg.task).TASK_NAME, cfg.eval_split)
    idx = [i for i, e in enumerate(eps)
           if cfg.eval_max_distance is None or e.start_geodesic_distance <= cfg.eval_max_distance]
    return idx if cfg.eval_episodes is None else idx[: cfg.eval_episodes]


def run_cell(cfg: DownstreamConfig, encoder_dir: Path | None, cell_dir: Path, progress: bool = True,
             videos: int = 0) -> dict:
    """Train (resuming if interrupted) and evaluate one seed; returns the cell's results. ``videos``:
    MP4s of the first N evaluated episodes in ``cell_dir/videos/`` (cells evaluated now)."""
    from crl_bench.envs.vector import make_vector_env

    cell_dir = Path(cell_dir)
    done = cell_dir / "cell.json"
    if done.exists():
        return load_json(done, redo_fix(cell_dir))
    start = time.perf_counter()
    dctx = distributed.init_from_environment(cfg.device)
    device = resolve_device(cfg.device)
    torch.manual_seed(cfg.seed)
    set_learner_threads()
    policy = build_policy(cfg, encoder_dir).to(device)
    policy_path = cell_dir / "policy.safetensors"
    if not policy_path.exists():
        envs = make_vector_env(cfg.task, cfg.num_envs, seed=distributed.worker_seed(cfg.seed), split="train",
                               **cfg.vector_kwargs(), **cfg.env_kwargs())
        try:
            PPOTrainer(cfg, envs, policy, cell_dir, label=f"{cfg.method} {envs.task}", device=device).train(
                resume=True, progress=progress)
        finally:
            envs.close()
        if dctx.is_main:
            save_state(policy_path, {"policy": policy.state_dict()}, {"config": asdict(cfg)})
    else:
        try:
            policy.load_state_dict(load_state(policy_path)[0]["policy"])
        except (CheckpointError, KeyError, RuntimeError) as e:
            raise CheckpointError(f"{policy_path} is not this cell's policy ({e}); {redo_fix(cell_dir)}") from None
    if not dctx.is_main:  # rank 0 evaluates; the other workers wait for its results
        distributed.barrier()
        return load_json(done, redo_fix(cell_dir))
    env = make_eval_env(cfg.task, cfg.eval_split, image_size=cfg.image_size, max_episode_steps=cfg.max_episode_steps)
    try:
        records = evaluate(env, PolicyAgent(policy, seed=cfg.seed), eval_episode_indices(cfg), seed=cfg.seed,
                           progress=progress, video_dir=cell_dir / "videos" if videos else None, videos=videos)
    finally:
        env.close()
    write_records(records, cell_dir / "episodes.jsonl")
    results = {"method": cfg.method, "task": cfg.task, "seed": cfg.seed, "episodes": len(records),
               "freeze_encoder": cfg.freeze_encoder and cfg.method != "scratch",
               "encoder_dir": str(encoder_dir) if encoder_dir else None, **summarize(records),
               "wall_s": round(time.perf_counter() - start, 1)}
    atomic_write_bytes(done, json.dumps(results, indent=2).encode())
    distributed.barrier()
    return results
