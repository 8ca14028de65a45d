"""A shared on-disk cache of the oracle's walks of a task's fixed episodes (frames, not features).

Behaviour cloning (and DAgger's iteration 0, ``beta = 1``) executes the oracle's action at every
step, so the walk of a fixed episode -- its frames, the oracle's labels, the previous actions and
the goal observation -- is the same for every method and seed; only the frozen encoder's features
differ. :class:`WalkCache` renders each walk once into ``<root>/<task>-<split>-<key digest>/`` and
every cell then only encodes the cached frames with its own encoder (:func:`encode_walks`,
batched, ``torch.no_grad``), which gives the features :func:`crl_bench.il.data.collect_episode`
computes live with ``beta = 1`` (``tests/il/test_il_walks.py``).

Layout and safety:

- ``key.json``: the cache key (:func:`walks_key`): task, split, image size, ``max_episode_steps``,
  the episode file's sha256 and a hash of the source of the code that renders and walks
  (:func:`render_code_hash`: ``crl_bench/envs``, ``scenes``, ``tasks`` and ``embodiment.py``). Any change gives another
  digest, so another directory: a stale cache is never read, it is just left behind.
- ``ep<index>.safetensors``: one walk, written atomically (:func:`crl_bench.files.atomic_write_bytes`)
  with its key digest, episode index and the sha256 of its tensors in the metadata. A build killed
  part-way leaves only complete walk files (and temp files, never read, removed by a later build
  once an hour old); the next use renders the missing ones. Sweeps may share a cache: each walk
  is written whole under its final name, so two writers of one walk only replace equal files.
  Reading checks the file's key, index and checksum and raises
  :class:`WalkCacheError` (the file and the fix) when a file is foreign or damaged. Only
  safetensors and JSON are read: nothing is unpickled.
"""

from __future__ import annotations

import hashlib
import json
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from crl_bench.files import RunFileError, atomic_write_bytes, exclusive
from crl_bench.il.data import Episode, episode_over, goal_observation, stored
from crl_bench.il.seq2seq import IMAGEGOAL_KEY
from crl_bench.models.policy import to_image

__all__ = ["FORMAT_VERSION", "Walk", "WalkCacheError", "WalkCache", "render_code_hash", "walks_key",
           "walk_oracle", "encode_walks", "RENDERED"]

FORMAT_VERSION = 1
"""Layout of a walk file; bump when it changes (a new key digest, so a new cache directory)."""
RENDER_PACKAGES = ("envs", "scenes", "tasks", "embodiment.py")
"""Parts of ``crl_bench`` (subpackages, or a module's file) whose source can change a rendered frame
or the oracle's walk."""
NO_ACTION = -1
"""``prev_actions`` at step 0 in a walk file (the policy's ``none_action`` when encoded)."""
STALE_TEMP_S = 3600.0
"""Temp files of walk writes older than this are a killed build's and removed (younger ones may be
another sweep's write in progress, sharing the cache)."""
RENDERED = {"episodes": 0}
"""Walks rendered by this process (tests count re-renders with it)."""


class WalkCacheError(RunFileError):
    """A walk cache file is foreign (another key) or damaged; the message names the file and the fix."""


@dataclass
class Walk:
    """One oracle walk of a fixed episode, as cached."""

    frames: np.ndarray
    """``(T, H, W, 3)`` uint8 the ``rgb`` observations the oracle acted on."""
    labels: np.ndarray
    """``(T,)`` int64 the oracle's (and executed) action at each step."""
    prev_actions: np.ndarray
    """``(T,)`` int64 the action before each step (:data:`NO_ACTION` at step 0)."""
    goal: dict[str, np.ndarray]
    """The raw goal observation: ``instruction`` ids and ``instruction_length``, ``objectgoal``, or
    the ``imagegoal`` uint8 ``(H, W, 3)`` image; empty for a task without one."""


def render_code_hash() -> str:
    """sha256 of the source files of :data:`RENDER_PACKAGES` (paths and bytes, in sorted order)."""
    root = Path(__file__).resolve().parents[1]
    h = hashlib.sha256(f"walks format {FORMAT_VERSION}".encode())
    for part in RENDER_PACKAGES:
        for p in sorted((root / part).rglob("*.py")) if (root / part).is_dir() else [root / part]:
            h.update(str(p.relative_to(root)).encode() + b"\0" + p.read_bytes() + b"\0")
    return h.hexdigest()


def walks_key(task: str, split: str, image_size: int, max_episode_steps: int) -> dict:
    """The key a cache of ``task``'s ``split`` walks is valid for (module docstring)."""
    from crl_bench.envs.episodes import episode_file

    return {"format_version": FORMAT_VERSION, "task": task, "split": split, "image_size": int(image_size),
            "max_episode_steps": int(max_episode_steps),
            "episodes_sha256": hashlib.sha256(episode_file(task, split).read_bytes()).hexdigest(),
            "render_code": render_code_hash()}


def _digest(key: dict) -> str:
    return hashlib.sha256(json.dumps(key, sort_keys=True).encode()).hexdigest()[:16]


def _tensors_sha(arrays: dict[str, np.ndarray]) -> str:
    h = hashlib.sha256()
    for name in sorted(arrays):
        a = np.ascontiguousarray(arrays[name])
        h.update(f"{name}:{a.dtype}:{a.shape}".encode())
        h.update(a.tobytes())
    return h.hexdigest()


@torch.no_grad()
def walk_oracle(env, episode_index: int, goal_key: str | None, max_steps: int, seed: int = 0) -> Walk:
    """Walk fixed episode ``episode_index`` of a single-env task with its oracle, keeping the frames
    (the steps of :func:`crl_bench.il.data.collect_episode` with ``beta = 1``)."""
    obs, _ = env.reset(seed=seed, options={"episode_index": int(episode_index)})
    goal = {k: v.numpy().astype(np.uint8) if k == IMAGEGOAL_KEY else v.numpy()
            for k, v in goal_observation(obs, goal_key).items()}
    frames, labels, prevs, prev = [], [], [], NO_ACTION
    for _ in range(max_steps):
        frames.append(obs["rgb"][0].cpu().numpy().astype(np.uint8))
        label = int(env.unwrapped.oracle_action()[0])
        labels.append(label)
        prevs.append(prev)
        obs, _, term, trunc, _ = env.step(label)
        prev = label
        if episode_over(term, trunc):
            break
    RENDERED["episodes"] += 1
    return Walk(np.stack(frames), np.asarray(labels, np.int64), np.asarray(prevs, np.int64), goal)


class WalkCache:
    """The oracle walks of ``task``'s fixed ``split`` episodes under ``root`` (module docstring).

    Args:
        root: the caches' parent directory (``crl-bench run``: ``<out>/il_walks``).
        task, split, image_size, max_episode_steps: what the walks are rendered with (the key).
        make_env: builds the single-env task on its fixed ``split`` episodes; called only when a
            walk is missing.
        goal_key: the task's goal observation key (``task_class(task).GOAL_KEY``).
    """

    def __init__(self, root: str | Path, task: str, split: str, image_size: int, max_episode_steps: int,
                 make_env: Callable[[], object], goal_key: str | None):
        self.key = walks_key(task, split, image_size, max_episode_steps)
        self.digest = _digest(self.key)
        self.dir = Path(root) / f"{task}-{split}-{self.digest}"
        self.make_env, self.goal_key, self.max_steps = make_env, goal_key, int(max_episode_steps)
        self._env = None
        self._checked = False

    @property
    def fix(self) -> str:
        """What to do about a foreign or damaged file of this cache."""
        return f"delete {self.dir} (it is rebuilt, the walks rendered again, on the next run)"

    def path(self, index: int) -> Path:
        """The walk file of fixed episode ``index``."""
        return self.dir / f"ep{int(index):05d}.safetensors"

    def _check_key(self) -> None:
        if self._checked:
            return
        kpath = self.dir / "key.json"
        if kpath.is_file():
            try:
                key = json.loads(kpath.read_text())
            except (OSError, ValueError) as e:
                raise WalkCacheError(f"{kpath} is damaged ({e}); {self.fix}") from None
            if key != self.key:
                raise WalkCacheError(f"{kpath} is the key of another walk cache ({_key_diff(key, self.key)}); "
                                     f"{self.fix}")
        else:
            atomic_write_bytes(kpath, (json.dumps(self.key, indent=2, sort_keys=True) + "\n").encode())
        now = time.time()
        for tmp in self.dir.glob(".*.tmp"):  # a killed write's leftovers (never read: not ep*.safetensors)
            if now - tmp.stat().st_mtime > STALE_TEMP_S:  # not a concurrent sweep's write in progress
                tmp.unlink(missing_ok=True)
        self._checked = True

    def missing(self, indices: list[int]) -> list[int]:
        """The episodes of ``indices`` without a walk file."""
        return [int(i) for i in indices if not self.path(i).is_file()]

    def ensure(self, indices: list[int], progress: bool = False) -> int:
        """Render (in index order) the walks of ``indices`` not yet cached; returns how many. One
        process renders into a cache at a time (a lock file in it): another waits, then renders only
        what is still missing."""
        self._check_key()
        if not self.missing(indices):
            return 0
        with exclusive(self.dir / ".lock", f"rendering the oracle walks in {self.dir}"):
            todo = sorted(set(self.missing(indices)))
            it = todo
            if progress and todo:
                from tqdm import tqdm

                it = tqdm(todo, desc=f"oracle walks {self.key['task']}/{self.key['split']}", leave=False)
            for i in it:
                if self._env is None:
                    self._env = self.make_env()
                self.write(i, walk_oracle(self._env, i, self.goal_key, self.max_steps))
        return len(todo)

    def write(self, index: int, walk: Walk) -> None:
        """Write one walk file atomically."""
        from safetensors.numpy import save

        arrays = {"frames": walk.frames, "labels": walk.labels, "prev_actions": walk.prev_actions,
                  **{f"goal.{k}": np.ascontiguousarray(v) for k, v in walk.goal.items()}}
        meta = {"key_digest": self.digest, "episode_index": str(int(index)), "sha256": _tensors_sha(arrays)}
        atomic_write_bytes(self.path(index), save(arrays, metadata=meta))

    def read(self, index: int) -> Walk:
        """The cached walk of episode ``index``, validated (:class:`WalkCacheError` if foreign or damaged)."""
        from safetensors import safe_open

        self._check_key()
        path = self.path(index)
        try:
            with safe_open(str(path), framework="numpy") as f:
                meta = f.metadata() or {}
                arrays = {k: f.get_tensor(k) for k in f.keys()}
        except FileNotFoundError:
            raise WalkCacheError(f"{path} is missing: the walk was never rendered; call ensure() first") from None
        except Exception as e:  # noqa: BLE001 - safetensors raises its own errors on a damaged file
            raise WalkCacheError(f"{path} is damaged ({type(e).__name__}: {e}); {self.fix}") from None
        if meta.get("key_digest") != self.digest or meta.get("episode_index") != str(int(index)):
            raise WalkCacheError(f"{path} is a walk of another cache or episode (key {meta.get('key_digest')}, "
                                 f"episode {meta.get('episode_index')}; expected {self.digest}, {index}); {self.fix}")
        if meta.get("sha256") != _tensors_sha(arrays):
            raise WalkCacheError(f"{path} is damaged (its checksum does not match its data); {self.fix}")
        goal = {k[len("goal."):]: v for k, v in arrays.items() if k.startswith("goal.")}
        return Walk(arrays["frames"], arrays["labels"], arrays["prev_actions"], goal)

    def close(self) -> None:
        """Close the env, if a walk was rendered."""
        if self._env is not None:
            self._env.close()
            self._env = None


def _key_diff(found: dict, expected: dict) -> str:
    diff = [f"{k}: {found.get(k)!r} != {expected.get(k)!r}" for k in sorted(set(found) | set(expected))
            if found.get(k) != expected.get(k)]
    return "; ".join(diff) or "same fields"


@torch.no_grad()
def encode_walks(walks: list[Walk], encoder, none_action: int, batch_frames: int = 256) -> list[Episode]:
    """The imitation episodes of ``walks``: their frames (and image goals) encoded by the frozen
    ``encoder`` ``batch_frames`` at a time (:class:`~crl_bench.il.seq2seq.RawFrames`: kept as uint8
    frames), the labels and previous actions as walked."""
    frames = [w.frames for w in walks] + [w.goal[IMAGEGOAL_KEY][None] for w in walks if IMAGEGOAL_KEY in w.goal]
    flat = np.concatenate(frames) if frames else np.zeros((0, 1, 1, 3), np.uint8)
    feats = torch.cat([stored(encoder(to_image(torch.from_numpy(flat[s:s + batch_frames]))).cpu())
                       for s in range(0, len(flat), batch_frames)]) if len(flat) else torch.zeros(0, 0)
    out, start = [], 0
    n_frames = sum(len(w.frames) for w in walks)
    goal_row = n_frames
    for w in walks:
        n = len(w.frames)
        prev = torch.from_numpy(w.prev_actions.astype(np.int64))
        prev[prev == NO_ACTION] = int(none_action)
        goal = {}
        for k, v in w.goal.items():
            if k == IMAGEGOAL_KEY:
                goal[k], goal_row = feats[goal_row], goal_row + 1
            else:
                goal[k] = torch.from_numpy(v.astype(np.int64))
        out.append(Episode(feats[start:start + n], torch.from_numpy(w.labels.astype(np.int64)), prev, goal))
        start += n
    return out
