"""Pretraining methods, one registry (:data:`METHODS`; tests iterate over it). A method is one file:
a :class:`~crl_bench.methods.base.Method` subclass under ``@register_method``; importing this package
registers the built-in ones below, and a user's method registers itself when its file is imported.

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

from crl_bench.methods import atc, counts, crl, imagenet, pointnav, rnd  # noqa: F401  (registration)
from crl_bench.methods.base import METHODS, Method

TABLE_ORDER = ("crl", "random", "random-stop", "counts", "rnd", "atc", "imagenet", "pointnav")
"""The built-in methods in the order tables and ``all`` list them (others follow as registered)."""
_registered = dict(METHODS)
METHODS.clear()  # the same dict, in table order
METHODS.update({name: _registered.pop(name) for name in TABLE_ORDER} | _registered)

__all__ = ["METHODS", "Method", "method_class"]


def method_class(name: str) -> type[Method]:
    """The method class of ``name``; ValueError naming the valid methods."""
    if name not in METHODS:
        raise ValueError(f"unknown method {name!r}; valid methods: {', '.join(METHODS)}")
    return METHODS[name]
