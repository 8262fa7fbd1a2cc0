"""Typed config loading: defaults, YAML, overrides and one-line errors naming key, value and source."""

from dataclasses import dataclass, field

import pytest

from focalad_rl.config import ConfigError, describe, load_config, param, save_config


@dataclass
class PPO:
    lr: float = param(3e-4, low=0.0, high=1.0)
    epochs: int = param(4, low=1)
    mode: str = param("clip", choices=("clip", "kl"))


@dataclass
class Root:
    seed: int = param(0, low=0)
    ppo: PPO = field(default_factory=PPO)
    scenarios: list[str] = param(["nominal"])  # noqa: RUF009  (param() is the config system's field)


def test_defaults_file_and_overrides_compose(tmp_path):
    path = tmp_path / "c.yaml"
    path.write_text("seed: 3\nppo:\n  epochs: 8\n")
    cfg = load_config(Root, path, ["ppo.lr=1e-5", "scenarios=[cut-in, merge]"])
    assert cfg.seed == 3 and cfg.ppo.epochs == 8 and cfg.ppo.lr == pytest.approx(1e-5)
    assert cfg.ppo.mode == "clip" and cfg.scenarios == ["cut-in", "merge"]


def test_int_is_accepted_for_float():
    assert load_config(Root, None, ["ppo.lr=1"]).ppo.lr == 1.0


@pytest.mark.parametrize("override, needle", [
    ("nope.x=1", "'nope'"),
    ("ppo.nope=1", "'ppo.nope'"),
    ("ppo.lr=2.0", "out of range [0.0, 1.0]"),
    ("ppo.epochs=0", "'ppo.epochs' = 0"),
    ("ppo.epochs=1.5", "expects an integer"),
    ("ppo.mode=bad", "not one of clip, kl"),
    ("seed.x=1", "'seed' is a value"),
    ("ppo.lr=.nan", "finite"),
    ("ppo", "KEY=VALUE"),
])
def test_bad_overrides_name_the_key(override, needle):
    with pytest.raises(ConfigError) as err:
        load_config(Root, None, [override])
    message = str(err.value)
    assert needle in message and "--set" in message and "\n" not in message


def test_bad_file_names_file_and_key(tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_text("ppo:\n  lr: fast\n")
    with pytest.raises(ConfigError, match=r"bad\.yaml: key 'ppo.lr' expects a number, got 'fast'"):
        load_config(Root, path)
    path.write_text("ppo: [1, 2\n")
    with pytest.raises(ConfigError, match=r"bad\.yaml: not valid YAML at line"):
        load_config(Root, path)
    with pytest.raises(ConfigError, match="not found"):
        load_config(Root, tmp_path / "missing.yaml")


def test_yaml_is_read_safely(tmp_path):
    """A YAML tag that would construct a Python object is refused, not executed."""
    path = tmp_path / "evil.yaml"
    marker = tmp_path / "pwned"
    path.write_text(f"seed: !!python/object/apply:os.system ['touch {marker}']\n")
    with pytest.raises(ConfigError):
        load_config(Root, path)
    assert not marker.exists()


def test_saved_config_round_trips(tmp_path):
    cfg = load_config(Root, None, ["ppo.lr=0.5", "seed=7"])
    path = save_config(cfg, tmp_path / "config.yaml")
    assert load_config(Root, path) == cfg


def test_describe_lists_every_leaf():
    keys = [row[0] for row in describe(Root)]
    assert keys == ["seed", "ppo.lr", "ppo.epochs", "ppo.mode", "scenarios"]


@dataclass
class Batch:
    total: int = param(100, low=1)
    per_batch: int = param(10, low=1)

    def __post_init__(self):
        if self.per_batch > self.total:
            raise ConfigError(f"per_batch={self.per_batch} exceeds total={self.total}")


def test_cross_field_checks_see_all_overrides_at_once():
    cfg = load_config(Batch, None, ["total=8", "per_batch=4"])  # total=8 alone would break per_batch=10
    assert (cfg.total, cfg.per_batch) == (8, 4)
    with pytest.raises(ConfigError, match="per_batch=9 exceeds total=8"):
        load_config(Batch, None, ["total=8", "per_batch=9"])


@dataclass
class Presets:
    """Two sections of one type with different defaults: presets as instances, not subclasses."""

    fast: PPO = field(default_factory=lambda: PPO(lr=0.1, epochs=9, mode="kl"))
    slow: PPO = field(default_factory=PPO)
    nested: Root = field(default_factory=lambda: Root(seed=5, ppo=PPO(epochs=7)))


def test_a_section_is_overlaid_onto_the_fields_default_instance(tmp_path):
    path = tmp_path / "c.yaml"
    path.write_text("fast:\n  lr: 0.2\nnested:\n  ppo:\n    lr: 0.3\n")
    for cfg in (load_config(Presets, path),
                load_config(Presets, None, ["fast.lr=0.2", "nested.ppo.lr=0.3"]),
                load_config(Presets, None, ["fast={lr: 0.2}", "nested={ppo: {lr: 0.3}}"])):
        assert cfg.fast == PPO(lr=0.2, epochs=9, mode="kl")  # the preset's epochs and mode, not the class's
        assert cfg.slow == PPO()
        assert cfg.nested == Root(seed=5, ppo=PPO(lr=0.3, epochs=7))
    # a whole section given with --set replaces the file's section: what it leaves out is the preset's
    cfg = load_config(Presets, path, ["fast={epochs: 2}"])
    assert cfg.fast == PPO(lr=0.1, epochs=2, mode="kl")


@dataclass
class BadPreset:
    ppo: PPO = field(default_factory=lambda: PPO(epochs=0))


def test_a_presets_own_values_are_checked_against_the_bounds():
    with pytest.raises(ConfigError, match=r"defaults: key 'ppo.epochs' = 0 is out of range"):
        load_config(BadPreset, None, ["ppo.lr=0.5"])


def test_a_replace_tag_drops_the_base_files_section(tmp_path):
    (tmp_path / "base.yaml").write_text("seed: 1\nppo:\n  epochs: 8\n  lr: 1.0e-5\n")
    (tmp_path / "merged.yaml").write_text("base: base.yaml\nppo:\n  epochs: 2\n")
    (tmp_path / "replaced.yaml").write_text("base: base.yaml\nppo: !replace\n  epochs: 2\n")
    merged, replaced = (load_config(Root, tmp_path / f"{n}.yaml") for n in ("merged", "replaced"))
    assert (merged.ppo.epochs, merged.ppo.lr) == (2, pytest.approx(1e-5))
    assert (replaced.ppo.epochs, replaced.ppo.lr, replaced.seed) == (2, pytest.approx(3e-4), 1)
    (tmp_path / "bad.yaml").write_text("base: base.yaml\nseed: !replace 3\n")
    with pytest.raises(ConfigError, match="bad.yaml: not valid YAML at line 2"):
        load_config(Root, tmp_path / "bad.yaml")
