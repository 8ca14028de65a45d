"""The registered crl-bench navigation tasks: importing this package imports every module in it,
so each task file's ``@register_env`` runs (a new task is one new file here; the registry,
:mod:`crl_bench.registry`, is built from what is registered)."""

import importlib as _importlib
import pkgutil as _pkgutil

from crl_bench.embodiment import ACTION_NAMES, AgentConfig  # noqa: F401
from crl_bench.envs.nav_base import NavEnv  # noqa: F401
from crl_bench.envs.vector import BatchedEnv, make_vector_env  # noqa: F401

for _module in _pkgutil.iter_modules(__path__):
    _importlib.import_module(f"{__name__}.{_module.name}")
