"""torchrl compatibility of the env PPO trains in (FinetuneEnvFactory: GymWrapper → RewardSum; the action is the
12 executed waypoints): check_env_specs alone, in SerialEnv and in ParallelEnv (spawned workers)."""

import pytest
import torch
from torchrl.envs import ParallelEnv, SerialEnv
from torchrl.envs.utils import check_env_specs

import focalad_rl.envs as E
from focalad_rl.algos.finetune_env import FinetuneEnvFactory as EnvFactory

SHORT = {"duration": 2.0}


@pytest.mark.parametrize("env_id", E.SUITE_IDS)
def test_check_env_specs_gym_wrapper(env_id):
    env = EnvFactory(env_id, SHORT)()
    torch.manual_seed(0)
    check_env_specs(env, seed=0)
    td = env.reset()
    assert td["agents"].shape == (16, 4, 8) and td["agents_valid"].dtype in (torch.int8, torch.bool)
    env.close()


def test_unknown_id_is_refused_by_name():
    with pytest.raises(ValueError, match="unknown scenario id 'focalad/nope-v0'"):
        EnvFactory("focalad/nope-v0")()


@pytest.mark.parametrize("env_id", ["focalad/nominal-v0", "focalad/adversarial-v0"])
def test_check_env_specs_serial(env_id):
    env = SerialEnv(2, EnvFactory(env_id, SHORT))
    check_env_specs(env, seed=0)
    env.close()


def test_check_env_specs_parallel_spawn():
    env = ParallelEnv(2, EnvFactory("focalad/cut-in-v0", SHORT), mp_start_method="spawn")
    try:
        check_env_specs(env, seed=0)
        rollout = env.rollout(3, break_when_any_done=False)
        assert rollout["next", "agents"].shape[:2] == (2, 3)
    finally:
        env.close()
