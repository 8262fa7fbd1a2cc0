"""One scenario registry: ``focalad_rl.scene.SCENARIOS``; every other list of scenarios derives from it or is
checked against it here."""

import gymnasium as gym

import focalad_rl.envs as suite
from focalad_rl import scene as S
from focalad_rl.data import config as data_config
from focalad_rl.envs import adversaries, scenarios, setups


def test_suite_ids_derive_from_the_registry():
    assert suite.SUITE_IDS == S.SUITE_IDS == tuple(S.env_id(n) for n in (*S.SCENARIOS, S.MIXTURE))
    assert S.env_id("cut-in") == "focalad/cut-in-v0" and S.SUITE_IDS[-1] == "focalad/adversarial-v0"
    assert tuple(suite._ENTRY) == S.SUITE_IDS
    assert S.ADVERSARIAL_SCENARIOS == tuple(n for n in S.SCENARIOS if n != "nominal")


def test_env_classes_and_gym_entry_points_match_the_registry():
    assert tuple(scenarios.ENV_CLASSES) == S.SUITE_IDS
    for env_id, cls in scenarios.ENV_CLASSES.items():
        assert cls.__name__ == suite._ENTRY[env_id]
        assert gym.registry[env_id].entry_point == f"focalad_rl.envs.scenarios:{cls.__name__}"
    for name in S.SCENARIOS:
        assert scenarios.ENV_CLASSES[S.env_id(name)].SCENARIO == name


def test_setups_and_adversary_parameters_cover_exactly_the_registry():
    assert tuple(setups.SETUPS) == S.SCENARIOS
    assert scenarios.ADVERSARIAL == S.ADVERSARIAL_SCENARIOS
    assert set(adversaries.PARAMS) == set(S.ADVERSARIAL_SCENARIOS)
    assert tuple(data_config.ADVERSARIAL_SCENARIOS) == S.ADVERSARIAL_SCENARIOS
