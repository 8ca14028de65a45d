"""One DD-PPO worker for tests/rl/test_distributed.py (run by torchrun, 2 processes, gloo).

Trains the CRL method (PPO policy + SimCLR representation) for a few updates on a fake batched
env whose frames depend on the worker's seed, then writes the worker's weights and a digest of
the data it collected to ``<out>/rank<r>.safetensors``.
"""

from __future__ import annotations

import sys
from pathlib import Path

import gymnasium as gym
import torch
from safetensors.torch import save_file

from crl_bench.methods import method_class
from crl_bench.models.encoders import make_encoder
from crl_bench.models.policy import ActorCritic
from crl_bench.profiles import get_profile
from crl_bench.rl import distributed
from crl_bench.rl.pretraining import pretraining_trainer

SIZE, HORIZON = 64, 6


class NoiseEnv:
    """The trainer's batched-env interface over random frames drawn from the reset seed."""

    task = "fake"

    def __init__(self, num_envs: int):
        self.num_envs = num_envs
        self.single_action_space = gym.spaces.Discrete(6)
        self.t = torch.zeros(num_envs, dtype=torch.long)
        self.gen = torch.Generator()
        self.digest = 0.0

    def _obs(self) -> dict:
        rgb = torch.randint(0, 256, (self.num_envs, SIZE, SIZE, 3), dtype=torch.uint8, generator=self.gen)
        self.digest += float(rgb.float().mean())
        return {"rgb": rgb}

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        self.gen.manual_seed(int(seed or 0))
        self.t.zero_()
        return self._obs(), {}

    def step(self, actions: torch.Tensor):
        self.t += 1
        trunc = self.t >= HORIZON
        self.t[trunc] = 0
        obs = self._obs()
        term = torch.zeros_like(trunc)
        info = {"done_mask": trunc.clone(), "final_obs": obs,
                "episode": {"episode_len": torch.full((self.num_envs,), HORIZON)}}
        return obs, (actions == 1).float(), term, trunc, info

    def close(self) -> None:
        pass


def main(out: Path) -> None:
    ctx = distributed.init_from_environment("cpu")
    torch.manual_seed(0)  # the same initial weights on every worker: the broadcast must keep them
    torch.set_num_threads(1)
    cfg = get_profile("smoke", method="crl", num_envs=2, rollout_steps=8, total_frames=3 * 8 * 2 * ctx.world_size,
                      rep_batch_size=8, checkpoint_every=100)
    method = method_class("crl")(cfg, torch.device("cpu"))
    policy = ActorCritic(make_encoder(cfg.policy_encoder, SIZE), None, hidden_size=cfg.hidden_size)
    if ctx.rank == 1:  # a different start on purpose: the broadcast from rank 0 must overwrite it
        with torch.no_grad():
            for p in policy.parameters():
                p.add_(1.0)
    envs = NoiseEnv(cfg.num_envs)
    before = {k: v.clone() for k, v in policy.state_dict().items()}
    trainer = pretraining_trainer(cfg, envs, policy, method, out / "run", device=torch.device("cpu"))
    summary = trainer.train(progress=False)
    tensors = {f"policy.{k}": v.contiguous() for k, v in policy.state_dict().items()}
    tensors.update({f"rep.{k}": v.contiguous() for k, v in method.export_encoder().state_dict().items()})
    changed = any(not torch.equal(before[k], v) for k, v in policy.state_dict().items()
                  if v.dtype.is_floating_point)
    tensors["meta"] = torch.tensor([envs.digest, float(summary["frames"]), float(changed), float(ctx.world_size)])
    save_file(tensors, str(out / f"rank{ctx.rank}.safetensors"))
    distributed.barrier()


if __name__ == "__main__":
    main(Path(sys.argv[1]))
