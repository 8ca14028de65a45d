"""Pretraining methods, one registry (tests iterate over it).

| name | exploration | representation |
|---|---|---|
| crl | PPO on the contrastive numerator reward | SimCLR |
| random | uniform random actions but STOP (a walker) | SimCLR |
| random-stop | uniform over all six actions, STOP ends the episode (the CRL authors' random agent) | SimCLR |
| counts | PPO on beta/sqrt(n) over SimHash codes of learned binary features | SimCLR |
| rnd | PPO on normalised RND prediction error | the predictor's encoder |
| atc | the crl policy's data | ATC (temporal positive, momentum target) |
| imagenet | none | torchvision ImageNet weights from a local file |
| pointnav | a PPO agent trained on CRL-PointNav-v0 | its visual encoder |
"""

from __future__ import annotations

from crl_bench.methods.atc import ATC
from crl_bench.methods.base import Method
from crl_bench.methods.counts import Counts
from crl_bench.methods.crl import CRL, RandomExploration, RandomStopExploration
from crl_bench.methods.imagenet import ImageNet
from crl_bench.methods.pointnav import PointNavAgent
from crl_bench.methods.rnd import RND

METHODS: dict[str, type[Method]] = {
    m.name: m for m in (CRL, RandomExploration, RandomStopExploration, Counts, RND, ATC, ImageNet, PointNavAgent)
}
"""Registered pretraining methods by name."""


def method_class(name: str) -> type[Method]:
    """The method class of ``name``; ValueError naming the valid methods."""
    if name not in METHODS:
        raise ValueError(f"unknown method {name!r}; valid methods: {', '.join(METHODS)}")
    return METHODS[name]
