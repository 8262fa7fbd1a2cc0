"""The suite's scenarios, one file each, registered here: one :func:`~focalad_rl.envs.registry.register` line per
scenario (which also registers its gymnasium id ``focalad/<name>-v0``), then the per-episode mixture.

A scenario file holds everything about one scenario, as highway-env's own env files do: its adversary parameter
ranges (``PARAMS``), its scripted vehicles, its setup (``place``: where the ego starts and the adversaries go),
its :class:`~focalad_rl.envs.registry.Scenario` (with the report label) and its env class. A new scenario is one
new file plus its line below; evaluation suites, mining, the adversary pool, the mixture, the report's labels
and the gym ids all read the registry (envs/registry.py). The shipped scenarios come first, in the order of the
scene contract (``focalad_rl.scene.SCENARIOS``: stored samples hold their index).
"""

from __future__ import annotations

from focalad_rl.envs.mixture import AdversarialMixtureEnv
from focalad_rl.envs.registry import check_contract, register, register_mixture
from focalad_rl.envs.scenarios.blind_spot import BlindSpotEnv
from focalad_rl.envs.scenarios.cut_in import CutInEnv
from focalad_rl.envs.scenarios.merge import MergeEnv
from focalad_rl.envs.scenarios.nominal import NominalEnv
from focalad_rl.envs.scenarios.sudden_brake import SuddenBrakeEnv
from focalad_rl.envs.scenarios.tailgate import TailgateEnv

register(NominalEnv)
register(CutInEnv)
register(SuddenBrakeEnv)
register(TailgateEnv)
register(BlindSpotEnv)
register(MergeEnv)
register_mixture(AdversarialMixtureEnv)
check_contract()

__all__ = ["AdversarialMixtureEnv", "BlindSpotEnv", "CutInEnv", "MergeEnv", "NominalEnv", "SuddenBrakeEnv",
           "TailgateEnv"]
