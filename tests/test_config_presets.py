"""Presets are instances (collect's splits, the demo's budgets): they equal the subclass presets they replaced,
field by field, and a YAML file or ``--set`` that gives one key of a preset keeps the preset's other values.

baseline-sb3's ``closed_loop`` section (``eval`` until #16 made the spelling one) was an instance preset already
(10 episodes per scenario) that the loader used to rebuild from the class: ``--set closed_loop.workers=2``
silently went back to 20 episodes. Now it keeps 10."""

from __future__ import annotations

import dataclasses
import json

import pytest
import yaml

from focalad_rl.algos.sb3_baseline import SB3BaselineConfig
from focalad_rl.commands.demo import DemoConfig
from focalad_rl.config import load_config
from focalad_rl.data.config import CollectConfig

#: asdict of the presets as the subclasses NominalTrainSplit, NominalValSplit, AdversarialValSplit (collect) and
#: FullBudget, QuickBudget (demo) defined them before issue #16 made them instances.
OLD_PRESETS = {
    (CollectConfig, "nominal_train"): {
        "episodes": 512, "seed_offset": 0, "scenarios": ["nominal"], "difficulty": 0.5, "survived_only": True,
        "expert_lapse_rate": 0.0},
    (CollectConfig, "nominal_val"): {
        "episodes": 64, "seed_offset": 100_000, "scenarios": ["nominal"], "difficulty": 0.5, "survived_only": True,
        "expert_lapse_rate": 0.0},
    (CollectConfig, "adversarial_val"): {
        "episodes": 100, "seed_offset": 200_000, "scenarios": ["cut-in", "sudden-brake", "tailgate", "blind-spot",
                                                              "merge"],
        "difficulty": 0.5, "survived_only": True, "expert_lapse_rate": 0.0},
    (DemoConfig, "budgets.full"): {
        "minutes": 10.0, "train_episodes": 24, "val_episodes": 6, "adversarial_val_episodes": 10,
        "episode_duration": 12.0, "finetune_frames": 1024, "frames_per_batch": 256, "minibatch_size": 64,
        "epochs": 2, "critic_warmup_iters": 1, "finetune_duration": 10.0, "closed_loop_episodes": 6,
        "closed_loop_duration": 15.0},
    (DemoConfig, "budgets.quick"): {
        "minutes": 3.0, "train_episodes": 6, "val_episodes": 2, "adversarial_val_episodes": 5,
        "episode_duration": 8.0, "finetune_frames": 128, "frames_per_batch": 64, "minibatch_size": 32,
        "epochs": 1, "critic_warmup_iters": 1, "finetune_duration": 8.0, "closed_loop_episodes": 2,
        "closed_loop_duration": 10.0},
    (SB3BaselineConfig, "closed_loop"): {
        "episodes_per_scenario": 10, "seed_base": 500_000, "difficulty": 0.5, "duration": 15.0, "workers": 1},
}
PRESETS = list(OLD_PRESETS)


def _section(config, dotted: str):
    for part in dotted.split("."):
        config = getattr(config, part)
    return config


def _other(field: dataclasses.Field, value):
    """A valid value different from ``value`` for ``field``."""
    if isinstance(value, bool):
        return not value
    if isinstance(value, list):
        return ["merge"]
    high = field.metadata.get("high")
    if isinstance(value, int):
        return value + 1
    return (value + high) / 2 if high is not None else value + 1.0


def _nested(dotted: str, leaf: dict) -> dict:
    for part in reversed(dotted.split(".")):
        leaf = {part: leaf}
    return leaf


@pytest.mark.parametrize("schema, section", PRESETS, ids=[s for _, s in PRESETS])
def test_presets_equal_the_subclass_presets_they_replaced(schema, section):
    assert dataclasses.asdict(_section(schema(), section)) == OLD_PRESETS[schema, section]
    assert dataclasses.asdict(_section(load_config(schema), section)) == OLD_PRESETS[schema, section]


@pytest.mark.parametrize("schema, section", PRESETS, ids=[s for _, s in PRESETS])
def test_one_key_of_a_preset_keeps_its_other_values(schema, section, tmp_path):
    fields = dataclasses.fields(_section(schema(), section))
    for field in fields:
        new = _other(field, OLD_PRESETS[schema, section][field.name])
        expected = {**OLD_PRESETS[schema, section], field.name: new}
        path = tmp_path / "c.yaml"
        path.write_text(yaml.safe_dump(_nested(section, {field.name: new})))
        for config in (load_config(schema, None, [f"{section}.{field.name}={json.dumps(new)}"]),
                       load_config(schema, path),
                       load_config(schema, None, [f"{section}={{{field.name}: {json.dumps(new)}}}"])):
            assert dataclasses.asdict(_section(config, section)) == expected, field.name
            for other in PRESETS:  # and every other preset stays as it was
                if other != (schema, section) and other[0] is schema:
                    assert dataclasses.asdict(_section(config, other[1])) == OLD_PRESETS[other]

