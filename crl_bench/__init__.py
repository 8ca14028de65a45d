"""crl-bench: Curious Representation Learning benchmark on ManiSkill3/SAPIEN.

``import crl_bench`` registers the navigation tasks (``CRL-Explore-v0``, ``CRL-PointNav-v0``,
``CRL-ObjectNav-v0``, ``CRL-ImageNav-v0``) with gymnasium through ManiSkill.
"""

__version__ = "0.1.0"

from crl_bench import envs  # noqa: E402,F401  (registers the tasks)
