"""The one frozen config: its choices and bounds beside its fields, one-line help, and reading a
config.json without the emulator."""

import dataclasses
import json
import subprocess
import sys
from pathlib import Path

import pytest

from jax_mario.config import ACTIONS, NETWORKS, SCHEDULES, VARIANTS, Bounds, Config

ROOT = Path(__file__).resolve().parents[1]


def test_reading_a_config_json_loads_no_emulator_and_no_jax():
    """A fresh interpreter reads a run's config.json from results/ through the run directory's reader:
    nothing of nes-py, gym-super-mario-bros, OpenCV, Gymnasium or JAX is imported."""
    run = ROOT / "results" / "demo" / "demo-seed0"
    code = ("import sys\nfrom jax_mario.storage import rundir\n"
            f"c = rundir.read_config({str(run)!r})\nprint(c.demo, c.restarts)\n"
            "print(sorted({m.split('.')[0] for m in sys.modules} & "
            "{'nes_py', 'gym_super_mario_bros', 'cv2', 'gymnasium', 'jax', 'jaxlib', 'flax', 'optax'}))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.split("\n")[:2] == ["search backward", "[]"]


def test_every_config_json_in_results_still_loads():
    """The logs of every run reported (results/**/config.json) read as configs of today's fields."""
    paths = sorted((ROOT / "results").rglob("config.json"))
    assert len(paths) > 20
    for path in paths:
        Config.from_dict(json.loads(path.read_text())["config"])


def test_the_parts_accept_exactly_the_configs_choices():
    """The config owns the tuples; the pure learner keeps its own (it imports no config), so they must agree."""
    from jax_mario.envs.actions import ACTION_SETS
    from jax_mario.learner import schedules, updates
    from jax_mario.learner.networks import FEATURES

    assert updates.VARIANTS == VARIANTS
    assert schedules.SCHEDULES == SCHEDULES
    assert tuple(ACTION_SETS) == ACTIONS
    assert tuple(FEATURES) == NETWORKS


def test_every_numeric_field_is_bounded_and_every_help_is_one_line():
    for f in dataclasses.fields(Config):
        assert "\n" not in f.metadata["help"] and len(f.metadata["help"]) <= 110, f.name
        numeric = isinstance(f.default, (int, float)) and not isinstance(f.default, bool)
        if numeric and f.name != "seed":  # any integer seeds a run
            assert f.metadata["bounds"] is not None or f.metadata["choices"] is not None, f.name


@pytest.mark.parametrize("bounds, inside, outside, text", [
    (Bounds(1), [1, 7], [0, -3], "must be >= 1"),
    (Bounds(0), [0, 2.5], [-1e-9], "must be >= 0"),
    (Bounds(0, low_open=True), [1e-9], [0], "must be > 0"),
    (Bounds(0, 1), [0, 1, 0.5], [-0.1, 1.1], "must be in [0, 1]"),
    (Bounds(0, 1, low_open=True), [1, 1e-9], [0], "must be in (0, 1]"),
    (Bounds(0, 1, high_open=True), [0, 0.999], [1], "must be in [0, 1)"),
])
def test_bounds_by_hand(bounds, inside, outside, text):
    assert all(bounds.holds(v) for v in inside) and not any(bounds.holds(v) for v in outside)
    assert str(bounds) == text


@pytest.mark.parametrize("field, value, message", [
    ("frame_skip", 0, "invalid --frame-skip: must be >= 1"),
    ("gamma", 1.5, r"invalid --gamma: must be in \[0, 1\]"),
    ("train_sticky", 1.0, r"invalid --train-sticky: must be in \[0, 1\)"),
    ("epsilon_decay", 0.0, r"invalid --epsilon-decay: must be in \(0, 1\]"),
    ("lr", 0.0, "invalid --lr: must be > 0"),
    ("stall_steps", 0, "invalid --stall-steps: must be >= 1"),
    ("variant", "dqn2", "invalid --variant 'dqn2': valid choices are dqn, dqn-target, ddqn"),
    ("world", 9, "invalid --world 9: valid choices are 1..8"),
    ("dueling", 1, "invalid --dueling: must be true or false"),
])
def test_a_bad_value_names_the_flag_and_what_is_valid(field, value, message):
    with pytest.raises(ValueError, match=message):
        Config(**{field: value})
    Config(stall_steps=None, total_steps=None)  # None: no limit, not a bound's breach


def test_the_settings_that_depend_on_one_another():
    with pytest.raises(ValueError, match="invalid --buffer-size: must hold at least one batch"):
        Config(buffer_size=16, batch_size=32)
    with pytest.raises(ValueError, match="invalid --restarts: backward starts from a demonstration"):
        Config(restarts="backward")
    with pytest.raises(ValueError, match="invalid --demo-repairs: repairs are searched"):
        Config(demo_repairs=2)
