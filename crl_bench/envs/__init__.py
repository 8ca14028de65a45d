"""The machinery the navigation tasks share: the base env (:class:`NavEnv`), vectorised envs
(:func:`make_vector_env`), episodes, the oracle, coverage, the camera and the video frame. The tasks
themselves are :mod:`crl_bench.tasks` (importing that package registers them)."""

from crl_bench.embodiment import ACTION_NAMES, AgentConfig  # noqa: F401
from crl_bench.envs.nav_base import NavEnv  # noqa: F401
from crl_bench.envs.vector import BatchedEnv, make_vector_env  # noqa: F401
