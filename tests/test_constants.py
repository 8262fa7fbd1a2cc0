"""Physical and interface constants have one home, focalad_rl/constants.py: no other module of the product binds
one of its names to a value of its own (importing it is the way), and the road is built with its lane width."""

import ast
from pathlib import Path

import gymnasium as gym

import focalad_rl.envs  # noqa: F401  (registers the focalad/* ids)
from focalad_rl import constants

ROOT = Path(__file__).resolve().parents[1]
NAMES = {name for name in vars(constants) if name.isupper()}


def _own_bindings(path: Path) -> list[str]:
    """Module-level ``NAME = ...`` of a constants name (imports do not count)."""
    tree = ast.parse(path.read_text(), filename=str(path))
    out = []
    for node in tree.body:
        targets = node.targets if isinstance(node, ast.Assign) else [node.target] if isinstance(node, ast.AnnAssign) \
            else []
        out += [f"{path.relative_to(ROOT)}:{node.lineno} {t.id}" for t in targets
                if isinstance(t, ast.Name) and t.id in NAMES]
    return out


def test_no_module_restates_a_shared_constant():
    assert {"LANE_WIDTH", "POLICY_DT", "MAX_BRAKING", "SPEED_LIMIT", "STOP_MARGIN", "CORRIDOR_MARGIN"} <= NAMES
    paths = [p for folder in ("focalad_rl", "envs", "algos") for p in (ROOT / folder).rglob("*.py")
             if p != ROOT / "focalad_rl" / "constants.py"]
    bad = [binding for path in paths for binding in _own_bindings(path)]
    assert not bad, "import these from focalad_rl.constants instead of defining them again:\n" + "\n".join(bad)


def test_the_road_uses_the_shared_lane_width_and_speed_limit():
    env = gym.make("focalad/merge-v0", config={"duration": 1.0})
    env.reset(seed=0)
    lanes = env.unwrapped.road.network.lanes_list()
    assert len(lanes) > 1 and all(lane.width_at(0.0) == constants.LANE_WIDTH for lane in lanes)  # ramp included
    assert env.unwrapped.config["speed_limit"] == constants.SPEED_LIMIT
