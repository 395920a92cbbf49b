"""Named presets: applied under explicit flags, recorded in config.json, refused with --resume."""

import json

import pytest

from jax_mario.cli.train import train_main
from jax_mario.config import Config
from jax_mario.presets import PRESETS, apply_preset
from jax_mario.storage.rundir import read_config


def test_every_preset_is_a_valid_config():
    for name, values in PRESETS.items():
        config = Config(**values)
        assert all(getattr(config, k) == v for k, v in values.items()), name


def test_explicit_flags_win_over_the_preset():
    settings = apply_preset("flag", {"num_envs": 1, "seed": 3})
    assert settings["num_envs"] == 1 and settings["seed"] == 3
    assert settings["n_step"] == 3 and settings["dueling"] is True
    assert apply_preset(None, {"seed": 3}) == {"seed": 3}


def test_an_unknown_preset_names_the_valid_ones():
    with pytest.raises(ValueError, match="valid presets are flag"):
        apply_preset("fast", {})


def test_train_records_the_preset_and_refuses_it_on_resume(tmp_path, capsys):
    d = tmp_path / "run"
    # 40 steps, before the preset's learning_starts: no update, only the bookkeeping.
    assert train_main(["--preset", "flag", "--env", "corridor", "--total-steps", "40", "--buffer-size", "300",
                       "--num-envs", "1", "--network", "small", "--run-dir", str(d), "--no-progress"]) == 0
    record = json.loads((d / "config.json").read_text())
    assert record["preset"] == "flag"
    config = read_config(d)
    assert (config.num_envs, config.buffer_size) == (1, 300)  # explicit
    assert (config.n_step, config.dueling, config.restarts, config.target_every) == (3, True, "frontier", 500)
    assert "preset flag:" in capsys.readouterr().err
    with pytest.raises(SystemExit) as e:
        train_main(["--resume", str(d), "--preset", "flag"])
    assert e.value.code == 2
    assert "--preset cannot be given with --resume" in capsys.readouterr().err


def test_train_without_a_preset_records_null_and_old_configs_still_read(tmp_path):
    d = tmp_path / "plain"
    assert train_main(["--env", "corridor", "--total-steps", "20", "--buffer-size", "300", "--run-dir", str(d),
                       "--network", "small", "--no-progress"]) == 0
    record = json.loads((d / "config.json").read_text())
    assert record["preset"] is None
    del record["preset"]  # as written before presets
    (d / "config.json").write_text(json.dumps(record))
    assert read_config(d).buffer_size == 300


def test_an_unknown_preset_exits_2(tmp_path, capsys):
    with pytest.raises(SystemExit) as e:
        train_main(["--preset", "fast", "--env", "corridor", "--run-dir", str(tmp_path / "x")])
    assert e.value.code == 2
    assert "valid presets are flag" in capsys.readouterr().err
    assert not (tmp_path / "x").exists()


def test_the_demo_preset_is_the_flag_preset_with_the_demonstration_and_the_backward_curriculum(tmp_path, capsys):
    demo, flag = PRESETS["demo"], PRESETS["flag"]
    assert (demo["demo"], demo["restarts"]) == ("search", "backward") and "restart_weights" not in demo
    own = ("restarts", "restart_weights", "eval_every", "epsilon_steps")  # the demo preset's own values
    assert {k: v for k, v in demo.items() if k in flag and k not in own} == \
        {k: v for k, v in flag.items() if k not in own}
    # On the corridor its demonstration is the corridor's shortest path; a few pre-training updates.
    d = tmp_path / "run"
    assert train_main(["--preset", "demo", "--env", "corridor", "--total-steps", "60", "--buffer-size", "300",
                       "--num-envs", "1", "--demo-pretrain", "5", "--learning-starts", "32", "--network", "small", "--run-dir", str(d),
                       "--no-progress"]) == 0
    config = read_config(d)
    assert (config.demo, config.restarts, config.demo_pretrain) == ("search", "backward", 5)
    err = capsys.readouterr().err
    assert "demonstration: the corridor's shortest path" in err and "pre-trained 5 updates" in err
