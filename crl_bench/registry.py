"""The task registry, built from the registered ``CRL-`` envs: one obvious place for the tasks.

Each task is one file under ``crl_bench/tasks/`` whose class (registered with ManiSkill's
``@register_env("CRL-<Name>-v0")``) declares what the harness needs: ``TASK_NAME`` (the short name
the CLI and harness use), ``GOAL_KEY`` (its goal observation), ``HAS_GOAL``, ``METRICS`` and
``TABLE_ORDER``. Every list of tasks (CLI choices, harness, tables, tests) comes from :func:`tasks`:
the built-in tasks and any other ``CRL-`` task registered by then (a user's own task file).

The registry sits below the tasks and imports nothing of crl-bench: its first lookup imports the
:data:`BUILTIN` package (ManiSkill, SAPIEN) by name, as gymnasium's registry imports an entry
point, never at import.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass

TASK_PREFIX = "CRL-"
"""Gym ids of crl-bench tasks start with this."""
BUILTIN = "crl_bench.tasks"
"""The package whose import registers the built-in tasks."""
TASK_ATTRIBUTES = ("TASK_NAME", "GOAL_KEY", "HAS_GOAL", "METRICS", "TABLE_ORDER")
"""What a task's env class declares for the harness (a registered ``CRL-`` env without them is no task)."""


@dataclass(frozen=True)
class TaskInfo:
    """A registered task: its short name, gym id and env class (whose attributes describe it)."""

    name: str
    gym_id: str
    cls: type

    @property
    def goal_key(self) -> str | None:
        return self.cls.GOAL_KEY

    @property
    def has_goal(self) -> bool:
        return bool(self.cls.HAS_GOAL)

    @property
    def metrics(self) -> tuple[str, ...]:
        return tuple(self.cls.METRICS)


def tasks() -> dict[str, TaskInfo]:
    """Every registered crl-bench task, ``{short name: TaskInfo}``, in table order (the built-in
    tasks are registered on the first call)."""
    importlib.import_module(BUILTIN)  # registration (a no-op once imported)
    from mani_skill.utils.registration import REGISTERED_ENVS

    found = [TaskInfo(spec.cls.TASK_NAME, uid, spec.cls) for uid, spec in REGISTERED_ENVS.items()
             if uid.startswith(TASK_PREFIX) and isinstance(spec.cls, type)
             and all(hasattr(spec.cls, a) for a in TASK_ATTRIBUTES)]
    names = [t.name for t in found]
    if len(set(names)) != len(names):
        raise RuntimeError(f"two registered tasks share a TASK_NAME: {sorted(names)}")
    return {t.name: t for t in sorted(found, key=lambda t: (t.cls.TABLE_ORDER, t.name))}


def task_names(goal: bool | None = None) -> tuple[str, ...]:
    """Short names of the registered tasks (``goal=True``: with a goal; ``False``: without)."""
    return tuple(n for n, t in tasks().items() if goal is None or t.has_goal == goal)


def task_info(name: str) -> TaskInfo:
    """The :class:`TaskInfo` of a short name or gym id; ValueError naming the valid tasks."""
    reg = tasks()
    for t in reg.values():
        if name in (t.name, t.gym_id):
            return t
    raise ValueError(f"unknown task {name!r}; valid tasks: {', '.join(reg)}")


def task_id(name: str) -> str:
    """Gym id of a short task name (a gym id is passed through)."""
    return task_info(name).gym_id


def task_class(name: str) -> type:
    """The env class of a task."""
    return task_info(name).cls
