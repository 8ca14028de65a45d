"""Profiles: field validation and the command line's FIELD=VALUE overrides."""

from __future__ import annotations

import pytest

from crl_bench.profiles import PretrainConfig, get_profile, parse_overrides


def test_overrides_are_typed_by_the_field_defaults():
    got = parse_overrides(PretrainConfig, ["house_steps=0", "stop_ends_episode=false", "rep_lr=1e-5",
                                           "reward_norm_stat=rollout_return_var", "reward_shuffle=1"])
    assert got == {"house_steps": 0, "stop_ends_episode": False, "rep_lr": 1e-5,
                   "reward_norm_stat": "rollout_return_var", "reward_shuffle": True}
    cfg = get_profile("small", **got)
    assert cfg.house_steps == 0 and not cfg.stop_ends_episode


@pytest.mark.parametrize("item, match", [("bogus=1", "FIELD one of"), ("house_steps", "FIELD=VALUE"),
                                         ("house_steps=many", "takes a int"), ("reward_norm=yes", "takes a bool"),
                                         ("extra=x", "cannot be set")])
def test_bad_overrides_are_named(item, match):
    with pytest.raises(ValueError, match=match):
        parse_overrides(PretrainConfig, [item])


@pytest.mark.parametrize("field, value", [("reward_norm_stat", "variance"), ("rep_sampling", "all"),
                                          ("house_steps", -1)])
def test_invalid_settings_are_named(field, value):
    with pytest.raises(ValueError, match=field):
        get_profile("small", **{field: value})
