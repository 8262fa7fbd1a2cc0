"""The scene contract's validator and frame conversion."""

import math

import numpy as np
import pytest
import torch

from focalad_rl import scene as S


def hand_made_scene():
    sc = S.empty_scene(with_data=True)
    sc["agents"][0, -1] = torch.tensor([10.0, 3.5, 1.0, 0.0, 2.0, 0.0, 5.0, 2.0])
    sc["agents_valid"][0] = True
    sc["ego_status"][0] = 25.0
    sc["map_valid"][:3] = True
    sc["critical"][0] = 0.8
    return sc


def test_hand_made_scene_passes():
    sc = hand_made_scene()
    assert S.validate_scene(sc, require_data=True) is sc
    batched = torch.stack([sc, sc])
    S.validate_scene(batched, require_data=True)


def test_wrong_shape_is_named():
    sc = hand_made_scene()
    del sc["agents"]
    sc["agents"] = torch.zeros(15, 4, 8)
    with pytest.raises(S.SceneError, match=r"'agents' has shape \[15, 4, 8\], expected \[\.\.\., 16, 4, 8\]"):
        S.validate_scene(sc)


def test_nan_is_named_with_index():
    sc = hand_made_scene()
    sc["ego_status"][2] = float("nan")
    with pytest.raises(S.SceneError, match=r"'ego_status' holds a non-finite value at index \[2\]"):
        S.validate_scene(sc, where="shard-0")


def test_missing_key_and_dtype_are_named():
    sc = hand_made_scene()
    del sc["map_valid"]
    with pytest.raises(S.SceneError, match="missing key 'map_valid'"):
        S.validate_scene(sc)
    sc = hand_made_scene()
    sc["agents_valid"] = sc["agents_valid"].float()
    with pytest.raises(S.SceneError, match="'agents_valid' has dtype torch.float32, expected torch.bool"):
        S.validate_scene(sc)
    sc = hand_made_scene()
    del sc["meta", "seed"]
    with pytest.raises(S.SceneError, match="meta.seed"):
        S.validate_scene(sc, require_data=True)
    S.validate_scene(sc)  # the observation part alone is still fine


def test_world_to_ego_flips_y_and_headings():
    # highway-env: y grows towards the right-hand lanes; a car one lane (4 m) to the right, 10 m ahead
    xy, h = S.world_to_ego(np.array([110.0, 4.0]), 0.1, ego_xy=np.array([100.0, 0.0]), ego_heading=0.0)
    np.testing.assert_allclose(xy, [10.0, -4.0])
    assert h == pytest.approx(-0.1)  # turning towards the right lanes is clockwise in the ego frame
    # a rotated ego: the point straight ahead along its heading lands on +x
    ego_h = 0.3
    ahead = np.array([math.cos(ego_h), math.sin(ego_h)]) * 5.0
    xy, h = S.world_to_ego(ahead, ego_h, np.zeros(2), ego_h)
    np.testing.assert_allclose(xy, [5.0, 0.0], atol=1e-12)
    assert h == pytest.approx(0.0)
    back = S.ego_to_world(np.array([[10.0, -4.0]]), np.array([100.0, 0.0]), 0.0)
    np.testing.assert_allclose(back, [[110.0, 4.0]])
    v = S.world_velocity_to_ego(np.array([0.0, 1.0]), 0.0)
    np.testing.assert_allclose(v, [0.0, -1.0])


def test_observation_dict_becomes_a_valid_scene():
    obs = {k: np.zeros(f.shape, dtype=np.int8 if f.kind == "bool" else np.float32)
           for k, f in S.SCENE_FIELDS.items() if not f.data_only}
    sc = S.scene_from_observation(obs)
    assert sc["agents_valid"].dtype == torch.bool
    S.validate_scene(sc)
