"""Held-out exploration: a pretraining run's policy, or a reference agent, explores fixed start
poses in unseen houses; every coverage metric (:mod:`crl_bench.envs.coverage`), mean (SE).

The episodes are ``CRL-Explore-v0``'s fixed ``val`` set (start poses in the 50 ``val`` houses,
never explored in pretraining), :data:`STEPS` steps each, with STOP ending an episode (the
pretraining protocol, ``stop_ends_episode``). A run's policy is rebuilt from its ``config.json``
and the weights of its last checkpoint, and explores with the run's image size and embodiment.
Reference agents (:data:`REFERENCE_AGENTS`): ``random``, the walker (uniform over the five
actions but STOP, so its episodes last :data:`STEPS` steps); ``random-stop``, the CRL authors'
random agent (uniform over all six, so its episodes end at its first STOP); ``forward-plus``
(forward, a random turn when blocked: Ramakrishnan et al., "An Exploration of Embodied Visual
Exploration", IJCV 2021), a simple agent that covers ground.

Each run or agent gets ``mean`` (over episodes) and ``se`` (over houses: an episode's house is the
cluster, the standard error of the per-house means); a method with several runs (seeds) gets the
mean and standard error over its runs' means (:func:`table`).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from crl_bench.bootstrap import mean_se
from crl_bench.embodiment import MOVE_FORWARD, TURN_LEFT, TURN_RIGHT
from crl_bench.files import NamedError, atomic_write_bytes
from crl_bench.metrics import COVERAGE_METRICS

STEPS = 500
"""Steps per held-out exploration episode (the paper's episode length)."""
REFERENCE_AGENTS = ("random", "random-stop", "forward-plus")
"""Agents that need no training (module doc)."""


class RandomWalker:
    """Uniform random actions, STOP included (``stops``, the CRL authors' agent) or not (the walker)."""

    def __init__(self, stops: bool, seed: int = 0):
        self.low = 0 if stops else 1
        self.rng = np.random.default_rng(seed)

    def reset(self) -> None:
        pass

    def act(self, observations: dict) -> int:
        return int(self.rng.integers(self.low, 6))


class ForwardPlus:
    """Forward until a move is blocked, then turn a random way for a random 1-3 turns
    (Ramakrishnan et al.'s forward-plus baseline, on the env's ``blocked`` flag)."""

    def __init__(self, env, seed: int = 0):
        self.env = env.unwrapped
        self.rng = np.random.default_rng(seed)
        self.turns: list[int] = []

    def reset(self) -> None:
        self.turns = []

    def act(self, observations: dict) -> int:
        if not self.turns and bool(self.env.last_collision[0]):
            self.turns = [int(self.rng.choice([TURN_LEFT, TURN_RIGHT]))] * int(self.rng.integers(1, 4))
        return self.turns.pop() if self.turns else MOVE_FORWARD


def run_config(run_dir: Path) -> dict:
    """The ``config.json`` of a pretraining run, with a named error when it is not one."""
    path = Path(run_dir) / "config.json"
    if not path.is_file():
        raise NamedError(f"{run_dir} is not a pretraining run directory (no config.json); give the --out of a "
                         "crl-bench pretrain run")
    return json.loads(path.read_text())


def policy_agent(run_dir: Path, seed: int = 0):
    """The exploration policy of a pretraining run (its last checkpoint), as a habitat agent."""
    from crl_bench.checkpoint import load_state
    from crl_bench.harness.downstream import PolicyAgent
    from crl_bench.models.encoders import make_encoder
    from crl_bench.models.policy import ActorCritic
    from crl_bench.rl.checkpointing import CHECKPOINT

    cfg = run_config(run_dir)
    ckpt = Path(run_dir) / CHECKPOINT
    if not ckpt.is_file():
        raise NamedError(f"{run_dir} has no checkpoint ({ckpt}); its method {cfg.get('method')!r} may have no policy "
                         "(random explorers: use --agent random or random-stop)")
    state, _ = load_state(ckpt)
    if "policy" not in state:
        raise NamedError(f"{run_dir}: method {cfg.get('method')!r} trains no exploration policy; use --agent "
                         "random or random-stop for its explorer")
    goal = "gps_compass" if cfg.get("gps_compass") else None
    policy = ActorCritic(make_encoder(cfg["policy_encoder"], cfg["image_size"]), goal, hidden_size=cfg["hidden_size"])
    policy.load_state_dict(state["policy"])
    return PolicyAgent(policy.eval(), seed=seed), cfg


def one_per_house(env) -> list[int]:
    """Indices of the first fixed episode of each house (houses are the unit of the standard error)."""
    seen, out = set(), []
    for k, ep in enumerate(env.unwrapped.fixed_episodes):
        if ep.house_index not in seen:
            seen.add(ep.house_index)
            out.append(k)
    return out


def evaluate_agent(agent_name: str | None, run_dir: Path | None, split: str = "val", episodes: int | None = None,
                   seed: int = 0, image_size: int = 64, progress: bool = True) -> tuple[list, str]:
    """Records of one agent (a reference agent by name, or ``run_dir``'s policy) on the held-out
    exploration episodes (the first of each house; ``episodes``: the first N of those), and its label."""
    import gymnasium as gym

    import crl_bench.tasks  # noqa: F401  (registers the tasks)
    from crl_bench.harness.evaluate import evaluate
    from crl_bench.profiles import run_label

    kwargs = {"image_size": image_size}
    if run_dir is not None:
        agent, cfg = policy_agent(run_dir, seed)
        label, kwargs = run_label(cfg), {"image_size": cfg["image_size"], **_embodiment(cfg)}
    elif agent_name not in REFERENCE_AGENTS:
        raise NamedError(f"unknown exploration agent {agent_name!r}; valid: {', '.join(REFERENCE_AGENTS)}, or "
                         "--policy RUN for a pretraining run's policy")
    env = gym.make("CRL-Explore-v0", split=split, num_envs=1, episodes="fixed", max_episode_steps=STEPS,
                   stop_ends_episode=True, **kwargs)
    try:
        if run_dir is None:
            stops = agent_name == "random-stop"
            agent = ForwardPlus(env, seed) if agent_name == "forward-plus" else RandomWalker(stops, seed)
            label = agent_name
        indices = one_per_house(env)[:episodes]
        return evaluate(env, agent, indices, seed=seed, progress=progress), label
    finally:
        env.close()


def _embodiment(cfg: dict) -> dict:
    """Env kwargs for the embodiment a run pretrained with (its ``agent``, default the habitat one,
    and its ``gps_compass``)."""
    from crl_bench.embodiment import agent_config

    return {"agent_config": agent_config(cfg.get("agent", "habitat_objectnav")),
            "gps_compass": bool(cfg.get("gps_compass", False))}


def summary(records: list) -> dict[str, dict]:
    """Per coverage metric: ``mean`` over episodes and ``se`` over houses (module doc), and
    ``steps`` (mean episode length)."""
    out = {}
    houses = np.array([r.episode_id.rsplit("-", 2)[-2] for r in records])
    for m in (*COVERAGE_METRICS, "steps"):
        v = np.array([float(getattr(r, m)) for r in records])
        per_house = [v[houses == h].mean() for h in dict.fromkeys(houses)]
        st = mean_se(per_house)
        out[m] = {"mean": float(v.mean()), "se": st["se"] if st["n"] > 1 else None, "houses": st["n"]}
    return out


def table(results: dict[str, list[dict]]) -> tuple[str, dict]:
    """Markdown table and numbers: per label, each metric's mean over its runs and, with several
    runs, the standard error over them (else the one run's SE over houses)."""
    rows = {}
    for label, runs in results.items():
        row = {"runs": len(runs)}
        for m in (*COVERAGE_METRICS, "steps"):
            means = [r[m]["mean"] for r in runs]
            st = mean_se(means)
            row[m] = {"mean": st["mean"], "se": st["se"] if len(runs) > 1 else runs[0][m]["se"],
                      "over": "runs" if len(runs) > 1 else "houses"}
        rows[label] = row
    cols = (*COVERAGE_METRICS, "steps")
    lines = ["| agent | runs | " + " | ".join(cols) + " |", "|---|---:|" + "---:|" * len(cols)]
    for label, row in rows.items():
        cells = [f"{row[m]['mean']:.3f} ({'–' if row[m]['se'] is None else format(row[m]['se'], '.3f')})" for m in cols]
        lines.append(f"| {label} | {row['runs']} | " + " | ".join(cells) + " |")
    lines += ["", f"Mean (standard error) of {STEPS}-step episodes from the first start pose of each house of the "
              "split; the SE is over a row's runs (seeds) where it has several, else over houses."]
    return "\n".join(lines) + "\n", rows


def write_table(results: dict[str, list[dict]], out: Path) -> Path:
    """``exploration_eval.md`` and ``.json`` in ``out``."""
    md, rows = table(results)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_bytes(out / "exploration_eval.md", md.encode())
    atomic_write_bytes(out / "exploration_eval.json", json.dumps(rows, indent=2).encode())
    return out / "exploration_eval.md"

