"""Small registries: one obvious place per concept (tests iterate over them).

- tasks: short name -> gym id (the task classes register themselves with ManiSkill/gymnasium)
"""

from __future__ import annotations

TASKS = {
    "explore": "CRL-Explore-v0",
    "pointnav": "CRL-PointNav-v0",
    "objectnav": "CRL-ObjectNav-v0",
    "imagenav": "CRL-ImageNav-v0",
}
"""Short task names used by the CLI and harness -> registered gym ids."""

GOAL_TASKS = ("pointnav", "objectnav", "imagenav")
"""Tasks with a goal, metrics and an oracle."""
EPISODE_TASKS = GOAL_TASKS + ("explore",)
"""Tasks with committed fixed episode sets (``tasks/<task>/<split>.json``)."""


def task_id(name: str) -> str:
    """Gym id of a short task name (a gym id is passed through); ValueError naming valid choices."""
    if name in TASKS.values():
        return name
    if name not in TASKS:
        raise ValueError(f"unknown task {name!r}; valid tasks: {', '.join(TASKS)}")
    return TASKS[name]


def task_class(name: str):
    """The env class of a task."""
    from mani_skill.utils.registration import REGISTERED_ENVS

    import crl_bench.envs  # noqa: F401  (registration)

    return REGISTERED_ENVS[task_id(name)].cls
