"""crl-bench: Curious Representation Learning benchmark on ManiSkill3/SAPIEN.

``import crl_bench.tasks`` registers the navigation tasks (``CRL-Explore-v0``, ``CRL-PointNav-v0``,
``CRL-ObjectNav-v0``, ``CRL-ImageNav-v0``, ``CRL-InstructionNav-v0``) with gymnasium through ManiSkill, as
``import mani_skill.envs`` does for ManiSkill's (``gym.make("crl_bench.tasks:CRL-PointNav-v0")``
imports it for you). ``import crl_bench`` alone imports neither ManiSkill nor SAPIEN, so the
checkpoint, table and leaderboard modules load without a renderer.
"""

__version__ = "0.1.0"
