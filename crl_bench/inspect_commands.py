"""The ``crl-bench`` commands that look at the environments rather than train: ``doctor`` (can
this machine render?), ``scene`` (a house's map and a frame), ``episodes`` (regenerate the fixed
episode sets) and ``evaluate`` (the oracle or a random agent on a task's fixed episodes)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Literal


def doctor() -> int:
    """Print versions and the rendering device; exit 1 with the fix when rendering is impossible."""
    from crl_bench.doctor import report

    text, ok = report()
    print(text, flush=True)
    return 0 if ok else 1


def _logged_episode(spec: str) -> dict:
    """The record ``FILE:EPISODE_ID`` of an ``episodes.jsonl``; a named error when it is missing."""
    path, _, episode_id = spec.rpartition(":")
    if not Path(path).is_file():
        raise FileNotFoundError(f"--episode {spec!r}: no file {path!r} (an episodes.jsonl of crl-bench evaluate --out)")
    for line in Path(path).read_text().splitlines():
        record = json.loads(line)
        if record.get("episode_id") == episode_id:
            return record
    raise ValueError(f"--episode {spec!r}: no episode {episode_id!r} in {path}")


def scene(split: str = "val", index: int = 3, out: Path = Path("runs/scene"), task: str = "objectnav",
          episode: str = "0", export: Path | None = None) -> int:
    """Write a top-down map (rooms, objects, an episode's shortest path) and a first-person frame.

    Args:
        split: scene split (pretrain, train, val, test), or an episode set of the task (its houses).
        index: house index within the split.
        out: output directory (``topdown.png``, ``first_person.png``).
        task: task whose fixed episodes are shown (pointnav, objectnav, imagenav, instructionnav).
        episode: which of that house's episodes to draw (an index), or ``FILE:EPISODE_ID``: a logged
            episode of an ``episodes.jsonl`` (``crl-bench evaluate --out``, a run's cells) drawn with
            the agent's trajectory (its task, split and house come from the record).
        export: also write the house as glTF binary (``.glb``: walls, floors, furniture, colours) for
            any viewer or another simulator.
    """
    import gymnasium as gym
    from PIL import Image

    from crl_bench.envs.episodes import load_episodes
    from crl_bench.registry import task_class, task_id
    from crl_bench.scenes.house import check_split, generate_house
    from crl_bench.scenes.topdown import draw_topdown

    if export is not None and export.suffix.lower() != ".glb":
        raise ValueError(f"--export writes glTF binary: give a .glb path, got {str(export)!r}")
    logged = None
    if ":" in episode:
        logged = _logged_episode(episode)
        task, split = logged["task"], logged["split"]
        index = int(logged["episode_id"].split("-")[2])
    elif not episode.isdigit():
        raise ValueError(f"--episode takes an index or FILE:EPISODE_ID, got {episode!r}")
    cls = task_class(task)
    scene_split = cls.scene_split_of(split)  # an episode set's houses (instructionnav's val_unseen: val)
    check_split(scene_split, index)
    house = generate_house(scene_split, index, cls.HOUSE_CONFIG)
    out.mkdir(parents=True, exist_ok=True)
    ep, ep_index = None, None
    if split in cls.EPISODE_SETS:
        eps = load_episodes(cls.TASK_NAME, split)
        mine = [i for i, e in enumerate(eps) if e.house_index == index]
        if logged is not None:
            ep_index = next((i for i in mine if eps[i].episode_id == logged["episode_id"]), None)
            if ep_index is None:
                raise ValueError(f"episode {logged['episode_id']} is not in tasks/{task}/{split}.json")
        elif mine:
            ep_index = mine[min(int(episode), len(mine) - 1)]
        ep = eps[ep_index] if ep_index is not None else None
    draw_topdown(house, out / "topdown.png", ep, cls.AGENT_RADIUS,
                 trajectory=logged["positions"] if logged is not None else None)
    if export is not None:
        from crl_bench.scenes.export import export_glb

        print(f"wrote {export_glb(house, export)}")
    if ep_index is not None:
        env = gym.make(task_id(task), split=split)
        obs, _ = env.reset(options={"episode_index": ep_index})
    else:
        env = gym.make("CRL-Explore-v0", split=scene_split, house_indices=[index])
        obs, _ = env.reset(seed=0)
    Image.fromarray(obs["rgb"][0].cpu().numpy()).save(out / "first_person.png")
    if "imagegoal" in obs:
        Image.fromarray(obs["imagegoal"][0].cpu().numpy()).save(out / "goal_image.png")
    env.close()
    print(f"wrote {out / 'topdown.png'} and {out / 'first_person.png'}" + (f" (episode {ep.episode_id})" if ep else ""))
    return 0


def episodes(task: str = "all", split: str = "all") -> int:
    """Regenerate the committed fixed episode sets under ``tasks/`` (and the files derived from
    them: InstructionNav's vocabulary, from its train set).

    Args:
        task: which task's sets to regenerate (a registered task's short name, or all).
        split: which set to regenerate (train, val, test; instructionnav: train, val_seen,
            val_unseen), or all of each task's.
    """
    from crl_bench.envs.episodes import write_episode_set
    from crl_bench.registry import task_class, task_names

    todo = [(t, s) for t in (task_names() if task == "all" else (task_class(task).TASK_NAME,))
            for s in task_class(t).EPISODE_SETS if split in ("all", s)]
    if not todo:
        raise ValueError(f"no task has an episode set {split!r}")
    for t, s in todo:
        for path in write_episode_set(task_class(t), s):
            print(f"wrote {path}")
    return 0


def evaluate(task: str = "objectnav",
             agent: Literal["oracle", "random", "random-stop", "forward-plus"] = "oracle", split: str | None = None,
             episodes: int | None = None, seed: int = 0, out: Path | None = None,
             profile: Literal["smoke", "small", "paper"] | None = None, video: Path | None = None,
             videos: int = 3, policy: tuple[Path, ...] = ()) -> int:
    """Evaluate the oracle or a random agent on a task's fixed episodes; print the mean metrics.

    ``--task explore`` is the held-out exploration evaluation (:mod:`crl_bench.harness.exploration`):
    500-step episodes from the first start pose of each ``val`` house, every coverage metric, mean
    (SE); ``--policy RUN ...`` explores with pretraining runs' policies (one row per method and
    variant, the SE over its runs), else with ``--agent random`` (the walker), ``random-stop`` (the
    CRL authors' random agent) or ``forward-plus``.

    Args:
        task: pointnav, objectnav, imagenav, instructionnav, or explore (coverage).
        agent: oracle (geodesic shortest-path follower) or random (uniform actions; on explore the
            walker without STOP), random-stop and forward-plus (explore only).
        policy: pretraining run directories whose exploration policies explore (task explore).
        split: episode set (train, val, test; instructionnav: train, val_seen, val_unseen); default:
            the task's validation set (``VAL_SPLIT``: val; instructionnav: val_unseen).
        episodes: evaluate only the first N episodes.
        seed: seed of the run (the random agent's actions).
        out: directory for ``episodes.jsonl`` and ``summary.json``.
        profile: evaluate on exactly the episodes (split, selection, step limit, image size) that
            this downstream profile's cells are evaluated on (overrides split and episodes).
        video: directory for MP4s of the first ``videos`` episodes (the agent's view beside the
            top-down map with the path, the goal and the metrics).
        videos: how many episodes ``video`` records.
    """
    from crl_bench.harness.evaluate import OracleAgent, RandomAgent, make_eval_env, summarize, write_records
    from crl_bench.registry import task_info

    if task == "explore" and (policy or agent != "oracle"):
        return _evaluate_exploration(agent, policy, split or "val", episodes, seed, out)
    if agent == "oracle" and not task_info(task).has_goal:
        raise ValueError(f"the {task} task has no goal, so no oracle; use --agent random, random-stop or "
                         "forward-plus, or --policy RUN")
    if policy or agent not in ("oracle", "random"):
        raise ValueError(f"--policy and --agent {agent} are for --task explore (the held-out exploration evaluation)")
    env_kwargs, indices = {}, None
    if profile is not None:
        from crl_bench.harness.downstream import eval_episode_indices
        from crl_bench.profiles import get_downstream_profile

        cfg = get_downstream_profile(profile, task)
        split, indices = cfg.eval_split, eval_episode_indices(cfg)
        env_kwargs = {"image_size": cfg.image_size, "max_episode_steps": cfg.max_episode_steps}
    split = task_info(task).cls.VAL_SPLIT if split is None else split
    env = make_eval_env(task, split, **env_kwargs)
    ag = OracleAgent(env) if agent == "oracle" else RandomAgent(seed=seed)
    if indices is None:
        n = len(env.unwrapped.fixed_episodes) if episodes is None else min(episodes, len(env.unwrapped.fixed_episodes))
        indices = list(range(n))
    n = len(indices)
    from crl_bench.harness.evaluate import evaluate as run_eval

    records = run_eval(env, ag, indices, seed=seed, video_dir=video, videos=videos)
    summary = summarize(records)
    print("| task | agent | split | episodes | " + " | ".join(summary) + " |")
    print("|---|---|---|---|" + "---|" * len(summary))
    print(f"| {task} | {agent} | {split} | {n} | " + " | ".join(f"{v:.3f}" for v in summary.values()) + " |")
    if video is not None:
        print(f"wrote {min(videos, n)} video(s) to {video}")
    if out is not None:
        write_records(records, out / "episodes.jsonl")
        (out / "summary.json").write_text(json.dumps({"task": task, "agent": agent, "split": split,
                                                      "episodes": n, **summary}, indent=2))
    env.close()
    return 0


def _evaluate_exploration(agent: str, policy: tuple[Path, ...], split: str, episodes: int | None, seed: int,
                          out: Path | None) -> int:
    """``crl-bench evaluate --task explore``: the policies of the runs (else the agent), a table."""
    from crl_bench.harness import exploration as X
    from crl_bench.harness.evaluate import write_records

    results: dict[str, list[dict]] = {}
    jobs = [(None, Path(p)) for p in policy] or [(agent, None)]
    for name, run in jobs:
        records, label = X.evaluate_agent(name, run, split=split, episodes=episodes, seed=seed)
        results.setdefault(label, []).append(X.summary(records))
        if out is not None:
            stem = run.name if run is not None else name
            write_records(records, Path(out) / "episodes" / f"{stem}.jsonl")
    md, _ = X.table(results)
    print(md, end="")
    if out is not None:
        print(f"wrote {X.write_table(results, out)}")
    return 0
