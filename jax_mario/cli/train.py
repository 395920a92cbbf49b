"""``bin/train.py``: train DQN, Nature DQN or Double DQN with the paper's settings as defaults, or
--resume a run from its checkpoint, or --fork it into a new run with some training settings changed;
every message a user reads about a run's start and end.

Exit codes: 0 done (or stopped by a signal with a checkpoint), 1 a run-time error (a bad or
mismatched file, a non-finite loss), 2 invalid flags.
"""

from __future__ import annotations

import sys
from pathlib import Path

from jax_mario.cli.common import Parser, fail
from jax_mario.config import Config, add_config_flags
from jax_mario.envs.actors import ActorError
from jax_mario.presets import apply_preset, describe, preset_names
from jax_mario.storage import rundir
from jax_mario.storage.chunkstore import saved_anything
from jax_mario.storage.files import FileError
from jax_mario.storage.fork import fork_run

RESUMABLE = {"total_steps", "episodes"}  # what --resume may change


def train_main(argv: list[str] | None = None) -> int:
    parser = Parser(
        prog="train.py",
        description="Train DQN, Nature DQN or Double DQN on Super Mario Bros with the paper's settings "
                    "(Grebenisan et al. 2019) as defaults.",
    )
    parser.add_argument("--resume", metavar="RUN_DIR", help="continue a run from its checkpoint, with its "
                        "own config; only --total-steps and --episodes may be given again")
    parser.add_argument("--fork", metavar="RUN_DIR", help="go on from RUN_DIR's newest checkpoint (its replay, "
                        "optimiser and episodes under way) in a new --run-dir, with the training settings given "
                        "changed (sticky actions, exploration, the target's epsilon, the budget); RUN_DIR untouched")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument("--preset", metavar="NAME", help=f"start from a named set of settings "
                        f"({', '.join(preset_names())}, see jax_mario/presets.py); flags given explicitly win")
    add_config_flags(parser)
    args = vars(parser.parse_args(argv))
    resume, progress_bar = args.pop("resume"), not args.pop("no_progress")
    preset, fork = args.pop("preset"), args.pop("fork")

    try:
        if fork is not None:
            if resume is not None or preset is not None:
                parser.error("--fork cannot be given with --resume or --preset: the fork keeps its source's config "
                             "but the settings given")
            if "run_dir" not in args:
                parser.error("--fork needs --run-dir NEW: the fork's own directory (its source stays as it is)")
            run_dir = Path(args.pop("run_dir"))
            if run_dir.exists():
                parser.error(f"{run_dir} already exists: a fork needs a new --run-dir")
            resume = fork  # the new directory is resumed: its checkpoint is the source's
            config = fork_run(Path(fork), run_dir, args)
            print(f"forked {fork} at agent step {rundir.checkpoint_meta(run_dir)['step']:,} into {run_dir}",
                  file=sys.stderr)
        elif resume is not None:
            if preset is not None:
                parser.error("--preset cannot be given with --resume: the run keeps the config it began with")
            extra = sorted(set(args) - RESUMABLE)
            if extra:
                flags = ", ".join("--" + e.replace("_", "-") for e in extra)
                parser.error(f"with --resume only --total-steps and --episodes may be given, not {flags}")
            run_dir = Path(resume)
            config = rundir.read_config(run_dir).continued(run_dir=str(run_dir), **args)
            if not saved_anything(run_dir / "checkpoint"):
                # Killed before its first checkpoint: nothing was saved that starting again could lose.
                print(f"{run_dir}: no checkpoint yet (the run stopped before its first, due every "
                      f"{config.checkpoint_every:,} agent steps): starting it again from its start", file=sys.stderr)
                preset, resume = rundir.read_preset(run_dir), None
                rundir.discard_outputs(run_dir)
        else:
            config = Config(**apply_preset(preset, args))
            run_dir = Path(config.run_dir) if config.run_dir else rundir.default_run_dir(config)
            if (run_dir / "config.json").exists():
                parser.error(f"{run_dir} already holds a run: pass --resume {run_dir}, or another --run-dir")
            config = config.replace(run_dir=str(run_dir))
            if config.init_params and not Path(config.init_params).is_file():
                parser.error(f"invalid --init-params {config.init_params}: no such file (give a params .msgpack, "
                             "e.g. a run's clear.msgpack or models/ddqn-1-1.msgpack)")
    except FileError as e:
        return fail(str(e))
    except ValueError as e:
        parser.error(str(e))

    from jax_mario.demo.cache import DemoError
    from jax_mario.training.devices import reserve_acting_device
    from jax_mario.training.trainer import Trainer

    reserve_acting_device()
    if preset is not None:
        print(describe(preset, args), file=sys.stderr)
    print(f"config: {config}\ndevice: {rundir.device_description()}\nrun directory: {run_dir}", file=sys.stderr)
    try:
        trainer = Trainer(config, run_dir, resume=resume is not None, progress_bar=progress_bar, preset=preset)
    except (FileError, MemoryError, ActorError, DemoError) as e:
        return fail(str(e))
    replay = trainer.replay
    print(f"replay buffer: {replay.capacity:,} transitions, {replay.nbytes / 1e9:.2f} GB of preallocated arrays",
          file=sys.stderr)
    loss = trainer.pretrain()
    if loss is not None:
        print(f"pre-trained {config.demo_pretrain} updates on the demonstration: loss {loss:.4f}", file=sys.stderr)
    outcome = trainer.run()
    print(report(outcome, run_dir), file=sys.stderr)
    return outcome.exit_code


def report(outcome, run_dir: Path) -> str:
    """The line that tells the user how a run ended (jax_mario.training.trainer.Outcome) and what to do next."""
    resume = f"python bin/train.py --resume {run_dir}"
    if outcome.reason == "nonfinite":
        return (f"error: the loss became NaN or infinite by agent step {outcome.steps}; stopped. The last good "
                f"checkpoint in {run_dir / 'checkpoint'} is kept.")
    if outcome.reason == "actor":
        return (f"error: {outcome.detail} at agent step {outcome.steps}; stopped with a checkpoint. "
                f"Resume with: {resume}")
    if outcome.reason == "file":
        return f"error: {outcome.detail}. Free space, then resume with: {resume}"
    if outcome.reason == "signal":
        return (f"{outcome.detail}: stopped at agent step {outcome.steps} (episode {outcome.episodes}) with a "
                f"checkpoint. Resume with: {resume}")
    return (f"done: {outcome.episodes} episodes, {outcome.steps} agent steps, {outcome.updates} updates in "
            f"{outcome.wall:.0f} s; params in {run_dir / 'params.msgpack'}")
