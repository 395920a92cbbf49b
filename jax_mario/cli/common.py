"""What every command line shares: the parser whose error is one line and exit 2, the error line of a
run-time failure (exit 1), and where a command finds the params and config it plays.

Exit codes of every command: 0 done (or stopped by a signal with a checkpoint), 1 a run-time error
(a bad or mismatched file, a non-finite loss), 2 invalid flags.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from jax_mario.config import Config
from jax_mario.storage import rundir


class Parser(argparse.ArgumentParser):
    """argparse with a one-line error: the problem and the valid choices, exit 2."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message} (see --help)\n")


def fail(message: str) -> int:
    """Print ``error: message`` on stderr and return 1, the exit code of a run-time error: one spelling
    of the error line for every command (train, evaluate, plot, export, bench, compare)."""
    print(f"error: {message}", file=sys.stderr)
    return 1


def params_source(source: Path, which: str = "last") -> tuple[Config, Path, bool | None]:
    """The config, params file and head of a run directory (its ``which`` params: last, best or clear)
    or of a params file: a shipped agent keeps its config beside it (jax_mario.storage.shipped), a bare file
    plays the defaults and says its head itself (None). FileNotFoundError names a missing best.msgpack
    or clear.msgpack."""
    from jax_mario.storage.shipped import read_model_config

    if source.is_dir():
        config, params_path = rundir.read_config(source), source / rundir.PARAMS_FILES[which]
        if not params_path.exists() and which != "last":
            raise FileNotFoundError(f"{params_path}: no such file ({rundir.MISSING[which]})")
        return config, params_path, config.dueling
    shipped = read_model_config(source)
    return (Config(), source, None) if shipped is None else (shipped, source, shipped.dueling)


def add_source_flags(parser: Parser) -> None:
    """The PARAMS_OR_RUN_DIR argument and --params, as evaluate.py and perturb.py take them."""
    parser.add_argument("source", nargs="?", metavar="PARAMS_OR_RUN_DIR",
                        help="a params.msgpack, or a run directory (its config sets the environment)")
    parser.add_argument("--params", choices=tuple(rundir.PARAMS_FILES), default="last", help="with RUN_DIR: its "
                        "last params (params.msgpack), those of its best evaluation during training (best.msgpack, "
                        "--eval-every), of its latest evaluation whose greedy episode cleared the level "
                        "(clear.msgpack), or their moving average (average.msgpack, --average-updates) (default last)")
    parser.add_argument("--ensemble", nargs="+", metavar="PARAMS", help="play the mean of the Q-values of "
                        "these params files and PARAMS_OR_RUN_DIR's (a snapshot ensemble, jax_mario.learner.ensemble); "
                        "every member must be the same network")


