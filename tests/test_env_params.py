"""The env config's schema is ``envs.config.EnvParams``, written with ``config.param()`` like every command's
config: the defaults, bounds and choices the env checks and docs/config.md prints are its fields' metadata."""

import dataclasses

import pytest

from focalad_rl.config import describe, load_config_dict, to_dict
from focalad_rl.constants import POLICY_DT, POLICY_FREQUENCY, SIMULATION_FREQUENCY
from focalad_rl.envs.config import KEYS, SECTIONS, EnvParams, check_env_config, default_env_config


def _leaves():
    """(dotted key, field) of every value of the schema."""
    for name, (field, _) in KEYS.items():
        yield name, field
    for section, specs in SECTIONS.items():
        for name, (field, _) in specs.items():
            yield f"{section}.{name}", field


def _config(key: str, value) -> dict:
    section, _, name = key.rpartition(".")
    return {section: {name: value}} if section else {key: value}


def test_the_schema_builds_through_the_config_machinery_and_is_the_envs_default():
    # _build checks every default against its own param() bounds
    assert load_config_dict(EnvParams, {}, source="env") == EnvParams()
    assert default_env_config() == to_dict(EnvParams())
    check_env_config(default_env_config())
    assert list(default_env_config()) == [f.name for f in dataclasses.fields(EnvParams)]
    assert [row[0] for row in describe(EnvParams)] == [key for key, _ in _leaves()]


#: keys checked against each other, and the partner their own bounds are tested beside (1 Hz decisions divide
#: every simulation frequency; the default 10 Hz simulation is a multiple of both policy bounds, 1 and 10 Hz)
PARTNERS = {"simulation_frequency": {"policy_frequency": 1}}


@pytest.mark.parametrize("key, field", [(k, f) for k, f in _leaves() if f.metadata["high"] is not None])
def test_the_env_checks_the_param_bounds(key, field):
    low, high = field.metadata["low"], field.metadata["high"]
    partner = PARTNERS.get(key, {})
    for ok in (low, high):
        check_env_config({**partner, **_config(key, ok)})
    for bad in (low - 1, high + 1):
        with pytest.raises(ValueError, match=rf"^env config '{key}' = {bad!r} is out of range \[{low}, {high}\]$"):
            check_env_config({**partner, **_config(key, bad)})


@pytest.mark.parametrize("config, simulation, policy", [
    ({"policy_frequency": 3}, 10, 3),  # the other key at its default, named by its value
    ({"simulation_frequency": 15}, 15, 2),
    ({"simulation_frequency": 10, "policy_frequency": 4}, 10, 4),
    ({"simulation_frequency": 1}, 1, 2),  # within its own bounds, but half a frame per decision
])
def test_the_policy_frequency_must_divide_the_simulation_frequency(config, simulation, policy):
    with pytest.raises(ValueError, match=rf"^env config 'simulation_frequency' = {simulation} must be a multiple "
                                         rf"of 'policy_frequency' = {policy}$"):
        check_env_config(config)


def test_frequencies_that_divide_pass():
    for simulation, policy in ((15, 5), (10, 10), (100, 1), (12, 2)):
        check_env_config({"simulation_frequency": simulation, "policy_frequency": policy})


def test_the_default_frequencies_are_the_scene_interface():
    """Plans and histories are sampled ``POLICY_DT`` apart: 2 Hz decisions over a 10 Hz simulation."""
    defaults = default_env_config()
    assert defaults["policy_frequency"] == POLICY_FREQUENCY == 1 / POLICY_DT == 2
    assert defaults["simulation_frequency"] == SIMULATION_FREQUENCY == 10
    assert SIMULATION_FREQUENCY % POLICY_FREQUENCY == 0


def test_choices_and_types_come_from_the_schema():
    with pytest.raises(ValueError, match=r"^env config 'ego_driver' = 'robot' is not one of \['policy', 'expert'\]$"):
        check_env_config({"ego_driver": "robot"})
    with pytest.raises(ValueError, match="^env config 'detection_noise.enabled' expects true/false, got 1$"):
        check_env_config({"detection_noise": {"enabled": 1}})
    with pytest.raises(ValueError, match="^env config 'lanes_count' expects an integer, got 3.5$"):
        check_env_config({"lanes_count": 3.5})
    check_env_config({"lanes_count": 3.0})  # as before: checked, not coerced; an integral float is an integer
