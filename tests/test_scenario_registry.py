"""One scenario registry (envs/registry.py, filled by envs/scenarios/__init__.py): every list of scenarios derives
from it, the scene contract's names are its first entries, and a new scenario is one file plus its registration
line (the toy scenario below reaches evaluation, mining, the pool, the mixture, the report and gym)."""

import json
import subprocess
import sys
import textwrap

import gymnasium as gym
import pytest

import focalad_rl.envs as suite
from focalad_rl import scene as S
from focalad_rl.data import config as data_config
from focalad_rl.envs import adversaries, registry
from focalad_rl.envs.scenarios.cut_in import CutInEnv
from focalad_rl.evaluation.closed_loop import SUITES
from focalad_rl.report.document import ABILITIES


def test_the_registry_starts_with_the_scene_contract():
    assert tuple(registry.SCENARIOS) == S.SCENARIOS
    assert registry.ADVERSARIAL == tuple(n for n in S.SCENARIOS if n != "nominal")
    assert suite.SUITE_IDS == registry.SUITE_IDS == tuple(S.env_id(n) for n in (*S.SCENARIOS, S.MIXTURE))
    assert S.env_id("cut-in") == "focalad/cut-in-v0" and suite.SUITE_IDS[-1] == "focalad/adversarial-v0"


def test_env_classes_and_gym_entry_points_come_from_the_registry():
    assert tuple(registry.ENV_CLASSES) == tuple(suite.SUITE_IDS)
    for env_id, cls in registry.ENV_CLASSES.items():
        assert gym.registry[env_id].entry_point == f"{cls.__module__}:{cls.__qualname__}"
    for name in registry.SCENARIOS:
        cls = registry.ENV_CLASSES[S.env_id(name)]
        assert cls.SCENARIO is registry.get(name) and cls.SCENARIO.name == name
        assert cls.__module__ == f"focalad_rl.envs.scenarios.{name.replace('-', '_')}"  # one file per scenario


def test_every_list_of_scenarios_is_the_registrys():
    assert SUITES["adversarial"] == registry.ADVERSARIAL
    assert set(adversaries.PARAMS) == set(registry.PARAMS) == set(registry.ADVERSARIAL)
    assert data_config.CollectConfig().adversarial_val.scenarios == list(registry.ADVERSARIAL)
    assert {n: ABILITIES[n] for n in registry.ADVERSARIAL} == {n: registry.get(n).label for n in registry.ADVERSARIAL}
    assert not registry.get("nominal").adversarial and all(registry.get(n).params for n in registry.ADVERSARIAL)


def test_bad_registrations_get_one_line():
    with pytest.raises(ValueError, match="'cut-in' .*already registered"):
        registry.register(CutInEnv)
    with pytest.raises(TypeError, match=r"object\.SCENARIO must be a focalad_rl.envs.registry.Scenario"):
        registry.register(object)
    with pytest.raises(ValueError, match="unknown scenario 'nope' .*known: nominal, cut-in"):
        registry.get("nope")
    assert tuple(registry.SCENARIOS) == S.SCENARIOS  # a refused registration leaves the registry as it was


#: A whole new scenario in one file: its parameter ranges, its scripted vehicle, its setup, its class and label.
TOY_FILE = '''
from focalad_rl.envs.adversaries import ParamRange, ScriptedVehicle
from focalad_rl.envs.base_env import FocalADEnv
from focalad_rl.envs.placement import random_lane
from focalad_rl.envs.registry import Scenario
from focalad_rl.envs.road import main_lane

PARAMS = {"gap": ParamRange(1.0, 0.4, "s", "time gap of the stopping car ahead"),
          "decel": ParamRange(4.0, 9.0, "m/s^2", "how hard it stops from the first decision on")}


class StoppingVehicle(ScriptedVehicle):
    def script(self):
        if self.clock < 0.0:
            return self.keep_lane(), self.cruise(self.target_speed)
        return self.keep_lane(), -self.params["decel"]


def place(env, p, rng):
    ego, v = env.vehicle, env.config["ego_speed"]
    lane = ego.lane_index[2]
    x = ego.position[0] + ego.LENGTH + p["gap"] * v
    return env.add_scripted(StoppingVehicle, main_lane(lane), x, v, p), [(lane, ego.position[0] - 10, x + 25)]


class ToyEnv(FocalADEnv):
    SCENARIO = Scenario("toy", label="stop for a stopping car", ego_lane=random_lane, place=place, params=PARAMS)
'''

#: Imports every consumer first (their tables are live), then the registration line, then uses each consumer.
TOY_DRIVER = '''
import json, sys
import gymnasium as gym
import focalad_rl.envs as suite
from focalad_rl.algos.adversary_pool import PoolConfig
from focalad_rl.config import load_config_dict
from focalad_rl.envs.pool_reader import check_pool
from focalad_rl.evaluation.closed_loop import compare_closed_loop, suite_scenarios
from focalad_rl.evaluation.mining import SEED_RANGES, candidate_params, mine
from focalad_rl.evaluation.policies import ConstantVelocity
from focalad_rl.report.document import ABILITIES

from focalad_rl.envs.registry import register
import toy_scenario
register(toy_scenario.ToyEnv)  # the registration line (envs/scenarios/__init__.py holds one per scenario)

out = {"suite_ids": list(suite.SUITE_IDS), "adversarial_suite": suite_scenarios(["adversarial"]),
       "label": ABILITIES.get("toy")}
result = compare_closed_loop([ConstantVelocity()], suites=["adversarial"], episodes_per_scenario=1, duration=2.0)
out["evaluated"] = sorted({r["scenario"] for r in result["policies"]["constant-velocity"]["records"]})
out["table"] = sorted(result["policies"]["constant-velocity"]["table"]["scenarios"])
seed = SEED_RANGES["held-out"][0]
out["candidate"] = sorted(candidate_params("toy", seed, 0, 1))
mined = mine(ConstantVelocity(), ["toy"], [seed], budget=1, duration=4.0)
out["mined"] = [(b["scenario"], b["draws"][0]["policy"]["failure"]) for b in mined["bases"]]
out["asr"] = sorted(mined["asr"])
out["pool_default"] = PoolConfig().scenarios
out["pool_config"] = load_config_dict(PoolConfig, {"scenarios": ["toy"]}).scenarios
entry = {"scenario": "toy", "seed": 7, "adversary": {"gap": 0.5, "decel": 8.0}}
out["pool_entry"] = check_pool({"format": "focalad-adversary-pool", "version": 1, "entries": [entry]}, "pool.json")
with open(sys.argv[1], "w") as f:
    json.dump({"format": "focalad-adversary-pool", "version": 1, "entries": [entry]}, f)
mixture = gym.make("focalad/adversarial-v0", config={"adversary_pool": {"file": sys.argv[1], "share": 1.0},
                                                     "adversarial_probability": 1.0, "duration": 1.0})
_, info = mixture.reset(seed=3)
out["mixture_pool"] = [info["scenario"], info["adversary"]["gap"], info["scenario_index"]]
drawn = gym.make("focalad/adversarial-v0", config={"scenario_weights": {"toy": 1.0}, "adversarial_probability": 1.0,
                                                   "duration": 1.0})
out["mixture_drawn"] = drawn.reset(seed=3)[1]["scenario"]
print(json.dumps(out))
'''


@pytest.mark.slow
def test_a_toy_scenario_file_plus_its_registration_line_reaches_every_consumer(tmp_path):
    """In a fresh process (registration changes global tables, which the other tests must not see)."""
    (tmp_path / "toy_scenario.py").write_text(textwrap.dedent(TOY_FILE))
    (tmp_path / "driver.py").write_text(textwrap.dedent(TOY_DRIVER))
    res = subprocess.run([sys.executable, str(tmp_path / "driver.py"), str(tmp_path / "pool.json")],
                         check=False, capture_output=True, text=True, cwd=tmp_path, timeout=600)
    assert res.returncode == 0, res.stderr[-3000:]
    out = json.loads(res.stdout.strip().splitlines()[-1])
    shipped = list(registry.ADVERSARIAL)
    assert out["suite_ids"] == [*suite.SUITE_IDS[:-1], "focalad/toy-v0", "focalad/adversarial-v0"]
    assert out["adversarial_suite"] == [*shipped, "toy"]
    assert out["label"] == "stop for a stopping car"
    assert out["evaluated"] == out["table"] == sorted([*shipped, "toy"])
    assert out["candidate"] == ["decel", "gap"]
    assert out["mined"] == [["toy", True]] and "toy" in out["asr"]  # constant velocity drives into it
    assert out["pool_default"] == [*shipped, "toy"] and out["pool_config"] == ["toy"]
    assert out["pool_entry"] == [{"scenario": "toy", "seed": 7, "adversary": {"gap": 0.5, "decel": 8.0}}]
    assert out["mixture_pool"] == ["toy", 0.5, len(S.SCENARIOS)]  # the next meta code after the contract's
    assert out["mixture_drawn"] == "toy"
