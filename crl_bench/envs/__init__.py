"""The registered crl-bench navigation tasks (importing this module registers them)."""

from crl_bench.embodiment import ACTION_NAMES, AgentConfig  # noqa: F401
from crl_bench.envs import explore, imagenav, objectnav, pointnav  # noqa: F401  (registration)
from crl_bench.envs.nav_base import NavEnv  # noqa: F401
from crl_bench.envs.vector import BatchedEnv, make_vector_env  # noqa: F401,E402
