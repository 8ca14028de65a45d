"""Profiles: field validation and the command line's FIELD=VALUE overrides."""

from __future__ import annotations

import dataclasses

import pytest

from crl_bench.profiles import PretrainConfig, get_profile, parse_overrides


def test_overrides_are_typed_by_the_field_defaults():
    got = parse_overrides(PretrainConfig, ["min_steps_per_house=0", "stop_ends_episode=false", "rep_lr=1e-5",
                                           "reward_norm_stat=rollout_return_var", "reward_shuffle=1"])
    assert got == {"min_steps_per_house": 0, "stop_ends_episode": False, "rep_lr": 1e-5,
                   "reward_norm_stat": "rollout_return_var", "reward_shuffle": True}
    cfg = get_profile("small", **got)
    assert cfg.min_steps_per_house == 0 and not cfg.stop_ends_episode


@pytest.mark.parametrize("item, match", [("bogus=1", "FIELD one of"), ("min_steps_per_house", "FIELD=VALUE"),
                                         ("min_steps_per_house=many", "takes a int"),
                                         ("reward_norm=yes", "takes a bool"), ("extra=x", "cannot be set")])
def test_bad_overrides_are_named(item, match):
    with pytest.raises(ValueError, match=match):
        parse_overrides(PretrainConfig, [item])


@pytest.mark.parametrize("field, value", [("reward_norm_stat", "variance"), ("rep_sampling", "all"),
                                          ("min_steps_per_house", -1)])
def test_invalid_settings_are_named(field, value):
    with pytest.raises(ValueError, match=field):
        get_profile("small", **{field: value})


def test_run_labels_name_variants_under_todays_field_names():
    from crl_bench.profiles import run_label

    assert run_label({"method": "crl", "min_steps_per_house": 10_000}) == "crl"
    assert run_label({"method": "crl", "min_steps_per_house": 0}) == "crl [min_steps_per_house=0]"
    assert run_label({"method": "crl", "house_steps": 0}) == "crl [min_steps_per_house=0]"  # an older run's config


def test_pretraining_and_downstream_name_the_house_schedule_alike():
    from crl_bench.profiles import get_downstream_profile, get_profile

    pre, down = get_profile("small"), get_downstream_profile("small", "objectnav")
    assert pre.env_kwargs(has_goal=False)["min_steps_per_house"] == pre.min_steps_per_house
    assert down.env_kwargs()["min_steps_per_house"] == down.min_steps_per_house
    assert pre.env_kwargs(has_goal=True)["episodes"] == "random" and "stop_ends_episode" not in pre.env_kwargs(True)


def test_each_methods_settings_are_defined_in_its_own_file():
    """A field named for a registered method (``counts_beta``) is declared in that method's module
    (its settings class, e.g. ``CountsSettings``), and the config's help text is its docstring there."""
    import inspect

    from crl_bench.config_flags import field_docs
    from crl_bench.methods import METHODS

    owned = 0
    for f in dataclasses.fields(PretrainConfig):
        method = next((m for m in METHODS if f.name.startswith(m + "_")), None)
        if method is None:
            continue
        declared = next(k for k in PretrainConfig.__mro__ if f.name in k.__dict__.get("__annotations__", {}))
        assert inspect.getmodule(declared) is inspect.getmodule(METHODS[method]), (f.name, declared)
        assert field_docs(PretrainConfig)[f.name] == field_docs(declared)[f.name]
        owned += 1
    assert owned >= 8  # counts (3), rnd (2), atc (3)
