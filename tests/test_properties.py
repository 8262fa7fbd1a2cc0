"""Property-based tests (hypothesis): config overrides, the scene validator and the trajectory action check
each give exactly the outcome an independent oracle predicts, on random inputs."""

import math
import re
from dataclasses import dataclass, field

import numpy as np
import pytest
import torch
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st

from focalad_rl import scene as S
from focalad_rl.config import ConfigError, load_config, param
from focalad_rl.envs.actions import X_RANGE, Y_RANGE, check_trajectory

FAST = settings(max_examples=40, deadline=None)


@dataclass
class Inner:
    rate: float = param(0.5, low=0.0, high=1.0)
    count: int = param(3, low=1, high=10)


@dataclass
class Schema:
    inner: Inner = field(default_factory=Inner)
    flag: bool = param(False)
    name: str = param("a")
    mode: str = param("x", choices=("x", "y"))
    big: int = param(5, low=0)


LEAVES = {"inner.rate": (float, 0.0, 1.0, None), "inner.count": (int, 1, 10, None), "flag": (bool, None, None, None),
          "name": (str, None, None, None), "mode": (str, None, None, ("x", "y")), "big": (int, 0, None, None)}


def expected(key: str, value):
    """The oracle: (accepted, coerced value) for `--set key=<value as YAML text>`."""
    kind, low, high, choices = LEAVES[key]
    if kind is float and isinstance(value, str):
        try:
            value = float(value)
        except ValueError:
            return False, None
    if isinstance(value, bool) != (kind is bool):
        return False, None
    if kind is int and not isinstance(value, int):
        return False, None
    if kind is float:
        if not isinstance(value, (int, float)) or not math.isfinite(value):
            return False, None
        value = float(value)
    if kind is str and not isinstance(value, str):
        return False, None
    if choices is not None and value not in choices:
        return False, None
    if kind in (int, float) and ((low is not None and value < low) or (high is not None and value > high)):
        return False, None
    return True, value


values = st.one_of(st.integers(-20, 20), st.floats(allow_nan=True, allow_infinity=True, width=32), st.booleans(),
                   st.sampled_from(["x", "y", "z", "1e-3", "inf", "nan", "yes", "[1, 2]", "{a: 1}", "", "0.5"]),
                   st.text(alphabet="abcxy01.-", max_size=6))


def as_yaml_text(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value) if math.isfinite(value) else {math.inf: ".inf", -math.inf: "-.inf"}.get(value, ".nan")
    return str(value)


@FAST
@given(key=st.sampled_from(sorted(LEAVES)), value=values)
def test_config_override_matches_oracle(key, value):
    text = as_yaml_text(value)
    try:
        parsed = yaml.safe_load(text) if text.strip() else ""
    except yaml.YAMLError:  # e.g. "...", YAML's document end: config._parse_override reads it as the plain string
        parsed = text
    ok, want = expected(key, parsed)
    if ok:
        config = load_config(Schema, overrides=[f"{key}={text}"])
        got = config
        for part in key.split("."):
            got = getattr(got, part)
        assert got == want and type(got) is type(want)
    else:
        with pytest.raises(ConfigError) as err:
            load_config(Schema, overrides=[f"{key}={text}"])
        assert f"'{key}'" in str(err.value) and "\n" not in str(err.value)


@FAST
@given(path=st.lists(st.sampled_from(["inner", "rate", "count", "flag", "nope", "mode"]), min_size=1, max_size=3))
def test_unknown_or_malformed_dotted_keys_are_named(path):
    key = ".".join(path)
    valid = key in LEAVES
    if valid:
        load_config(Schema, overrides=[f"{key}={'x' if key == 'mode' else 'true' if key == 'flag' else 1}"])
        return
    with pytest.raises(ConfigError) as err:
        load_config(Schema, overrides=[f"{key}=1"])
    assert "\n" not in str(err.value) and "'" in str(err.value)


# ---------------------------------------------------------------- scene validator

FLOAT_KEYS = [k for k, f in S.SCENE_FIELDS.items() if f.kind == "float"]
BOOL_KEYS = [k for k, f in S.SCENE_FIELDS.items() if f.kind == "bool"]


@FAST
@given(batch=st.lists(st.integers(1, 3), max_size=2), key=st.sampled_from(sorted(S.SCENE_FIELDS)),
       fault=st.sampled_from(["none", "missing", "shape", "dtype", "nonfinite"]), data=st.data())
def test_scene_validator_reports_exactly_the_fault(batch, key, fault, data):
    scene = S.empty_scene(tuple(batch), with_data=True)
    field_ = S.SCENE_FIELDS[key]
    value = scene[key]
    if fault == "nonfinite" and field_.kind == "bool":
        fault = "none"
    if fault == "none":
        if field_.kind == "float":  # any float dtype is fine
            scene[key] = value.to(data.draw(st.sampled_from([torch.float16, torch.float32, torch.float64])))
        S.validate_scene(scene, require_data=True)
        return
    if fault == "missing":
        del scene[key]
        message = f"missing key '{key}'"
    elif fault == "shape":
        dim = data.draw(st.integers(0, len(field_.shape) - 1))
        shape = list(value.shape)
        shape[len(batch) + dim] += data.draw(st.integers(1, 3))
        scene = _with(scene, key, torch.zeros(shape, dtype=value.dtype))
        message = f"key '{key}' has shape {shape}"
    elif fault == "dtype":
        wrong = torch.int64 if field_.kind == "float" else data.draw(st.sampled_from([torch.float32, torch.uint8]))
        scene[key] = value.to(wrong)
        message = f"key '{key}' has dtype {wrong}"
    else:
        flat = value.clone().reshape(-1)
        spots = data.draw(st.lists(st.integers(0, flat.numel() - 1), min_size=1, max_size=4, unique=True))
        for spot in spots:
            flat[spot] = data.draw(st.sampled_from([math.nan, math.inf, -math.inf]))
        scene[key] = flat.reshape(value.shape)
        first = list(np.unravel_index(min(spots), tuple(value.shape)))
        message = f"key '{key}' holds a non-finite value at index {[int(i) for i in first]}"
    with pytest.raises(S.SceneError) as err:
        S.validate_scene(scene, require_data=True, where="w")
    assert str(err.value).startswith(f"w: {message}"), (str(err.value), message)


def _with(scene, key, tensor):
    """``scene`` with ``key`` set to a tensor of a different shape (a TensorDict would refuse a bad batch)."""
    from tensordict import TensorDict

    items = {k: scene.get(k) for k in scene.keys()}  # noqa: SIM118 - iterating a TensorDict walks its batch
    items[key] = tensor
    return TensorDict(items, batch_size=scene.batch_size)


# ---------------------------------------------------------------- trajectory action check

coords = st.one_of(st.floats(-200, 200, width=32), st.sampled_from([math.nan, math.inf, -math.inf, -5.0, 130.0,
                                                                    -20.0, 20.0, 130.001, -20.001]))


@FAST
@given(points=st.lists(coords, min_size=12, max_size=12), flat=st.booleans())
def test_action_check_accepts_exactly_or_names_the_waypoint(points, flat):
    arr = np.asarray(points, dtype=np.float64).reshape(12 if flat else (6, 2))
    wp = arr.reshape(6, 2)
    finite = np.isfinite(wp).all(axis=1)
    out_x = (wp[:, 0] < X_RANGE[0]) | (wp[:, 0] > X_RANGE[1])
    out_y = (wp[:, 1] < Y_RANGE[0]) | (wp[:, 1] > Y_RANGE[1])
    if not finite.all():
        bad = f"waypoint {int(np.flatnonzero(~finite)[0])} is not finite"
    elif out_x.any():
        bad = f"waypoint {int(np.flatnonzero(out_x)[0])} x ="
    elif out_y.any():
        bad = f"waypoint {int(np.flatnonzero(out_y)[0])} y ="
    else:
        bad = None
    if bad is None:
        got = check_trajectory(arr)
        assert np.array_equal(got, wp)  # accepted exactly as given: never clipped
    else:
        with pytest.raises(ValueError, match=re.escape(bad)):
            check_trajectory(arr)


@FAST
@given(shape=st.lists(st.integers(0, 13), min_size=0, max_size=3))
def test_action_check_refuses_other_shapes(shape):
    if tuple(shape) in ((12,), (6, 2)):
        return
    with pytest.raises(ValueError, match=re.escape(f"has shape {list(shape)}")):
        check_trajectory(np.zeros(shape))
