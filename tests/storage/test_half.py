"""Params at half precision (export.py --float16): the casts by hand, the figures of the half file only, and a
shipped stage agent played greedily along the same path at float16 as at float32, on the emulator."""

from __future__ import annotations

import csv
import json
import shutil
from pathlib import Path

import jax
import numpy as np
from flax import serialization
from runs import corridor

from jax_mario.cli.evaluate import evaluate_main
from jax_mario.cli.export import export_main
from jax_mario.cli.train import train_main
from jax_mario.storage import half
from jax_mario.storage.checkpoint import load_params

MODELS = Path(__file__).resolve().parents[2] / "models"


def test_half_rounds_floats_to_11_bits_and_widen_reads_them_back_as_float32():
    params = {"params": {"Dense_0": {"kernel": np.array([1 / 3, 65504.0, -2.0], np.float32)},
                         "steps": np.array([7], np.int32)}}
    h = half.to_half(params)
    assert h["params"]["Dense_0"]["kernel"].dtype == np.float16 and h["params"]["steps"].dtype == np.int32
    # 1/3 in 11 significant bits: 0x3555 = 1365/4096; 65504 is float16's largest; -2 exact
    assert half.widen(h)["params"]["Dense_0"]["kernel"].tolist() == [1365 / 4096, 65504.0, -2.0]
    assert half.widen(h)["params"]["Dense_0"]["kernel"].dtype == np.float32
    assert half.is_half(h) and not half.is_half(params) and half.widen(params)["params"]["steps"].tolist() == [7]


def test_a_float16_export_is_half_the_bytes_and_keeps_the_figures_of_its_own_file_only(tmp_path, capsys):
    run = tmp_path / "run"
    assert train_main([*corridor(1), "--run-dir", str(run), "--total-steps", "100"]) == 0
    full, small = tmp_path / "full.msgpack", tmp_path / "small.msgpack"
    assert export_main([str(run), "--params", "last", "--out", str(full)]) == 0
    assert export_main([str(run), "--params", "last", "--float16", "--out", str(small)]) == 0
    assert "at float16" in capsys.readouterr().out
    assert json.loads(small.with_suffix(".json").read_text())["model"]["dtype"] == "float16"
    on_disk = serialization.msgpack_restore(small.read_bytes())
    assert half.is_half(on_disk) and small.stat().st_size < 0.6 * full.stat().st_size
    loaded = load_params(small)  # widened: the network's dtype
    assert all(np.asarray(x).dtype == np.float32 for x in jax.tree.leaves(loaded))
    figures = {}
    for name, path in (("full", full), ("small", small)):
        assert evaluate_main([str(path), "--episodes", "2", "--epsilon", "0.3", "--seed", "3", "--json"]) == 0
        figures[name] = tmp_path / f"{name}-eval.json"
        figures[name].write_text(capsys.readouterr().out)
    again = tmp_path / "again.msgpack"
    assert export_main([str(run), "--params", "last", "--float16", "--out", str(again), "--figures",
                        str(figures["small"])]) == 0
    assert again.read_bytes() == small.read_bytes()
    assert export_main([str(run), "--params", "last", "--float16", "--out", str(tmp_path / "x" / "no.msgpack"),
                        "--figures", str(figures["full"])]) == 1  # measured at float32: not this file's figure
    assert "measured other params" in capsys.readouterr().err and not (tmp_path / "x").exists()


def _greedy_trace(model: Path, trace: Path, capsys) -> tuple[list, dict]:
    assert evaluate_main([str(model), "--episodes", "1", "--epsilon", "0", "--trace", str(trace), "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    with trace.open() as f:
        return [(r["x_pos"], r["action"]) for r in csv.DictReader(f)], result


def test_a_shipped_stage_agent_at_float16_plays_its_greedy_path_to_the_axe(tmp_path, capsys):
    source = MODELS / "ddqn-1-4.msgpack"  # a castle of ~220 agent steps: the shortest shipped clear
    small = tmp_path / "ddqn-1-4.msgpack"
    small.write_bytes(serialization.to_bytes(half.to_half(serialization.msgpack_restore(source.read_bytes()))))
    shutil.copyfile(source.with_suffix(".json"), small.with_suffix(".json"))
    path32, result32 = _greedy_trace(source, tmp_path / "full.csv", capsys)
    path16, result16 = _greedy_trace(small, tmp_path / "half.csv", capsys)
    assert result16["win_rate"] == result32["win_rate"] == 1.0
    assert path16 == path32 and len(path32) > 100  # the same actions at the same x_pos, step for step
