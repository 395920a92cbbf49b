"""Command-line entry points behind the thin scripts in bin/: train.py, evaluate.py and perturb.py here,
and the parser and error line every command shares; the others live with their layer (export: jax_mario.storage.shipped,
plot.py: jax_mario.cli.plot, bench.py: jax_mario.cli.bench, compare.py and sweep.py:
jax_mario.experiments), so that the core imports none of the layers above it.

Exit codes: 0 done (or stopped by a signal with a checkpoint), 1 a run-time error
(a bad or mismatched file, a non-finite loss), 2 invalid flags.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from jax_mario.storage import rundir
from jax_mario.envs.actors import ActorError
from jax_mario.storage.chunkstore import CheckpointError, saved_anything
from jax_mario.config import Config, add_config_flags
from jax_mario.presets import apply_preset, describe, preset_names

RESUMABLE = {"total_steps", "episodes"}


class Parser(argparse.ArgumentParser):
    """argparse with a one-line error: the problem and the valid choices, exit 2."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message} (see --help)\n")


def fail(message: str) -> int:
    """Print ``error: message`` on stderr and return 1, the exit code of a run-time error: one spelling
    of the error line for every command (train, evaluate, plot, export, bench, compare)."""
    print(f"error: {message}", file=sys.stderr)
    return 1


def train_main(argv: list[str] | None = None) -> int:
    parser = Parser(
        prog="train.py",
        description="Train DQN, Nature DQN or Double DQN on Super Mario Bros with the paper's settings "
                    "(Grebenisan et al. 2019) as defaults.",
    )
    parser.add_argument("--resume", metavar="RUN_DIR", help="continue a run from its checkpoint, with its "
                        "own config; only --total-steps and --episodes may be given again")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument("--preset", metavar="NAME", help=f"start from a named set of settings "
                        f"({', '.join(preset_names())}, see jax_mario/presets.py); flags given explicitly win")
    add_config_flags(parser)
    args = vars(parser.parse_args(argv))
    resume, progress_bar = args.pop("resume"), not args.pop("no_progress")
    preset = args.pop("preset")

    try:
        if resume is not None:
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
    except CheckpointError as e:
        return fail(str(e))
    except ValueError as e:
        parser.error(str(e))

    from jax_mario.demo.search import DemoError
    from jax_mario.training.trainer import Trainer, reserve_acting_device

    reserve_acting_device()
    if preset is not None:
        print(describe(preset, args), file=sys.stderr)
    print(f"config: {config}\ndevice: {rundir.device_description()}\nrun directory: {run_dir}", file=sys.stderr)
    try:
        trainer = Trainer(config, run_dir, resume=resume is not None, progress_bar=progress_bar, preset=preset)
    except (CheckpointError, MemoryError, ActorError, DemoError) as e:
        return fail(str(e))
    replay = trainer.replay
    print(f"replay buffer: {replay.capacity:,} transitions, {replay.nbytes / 1e9:.2f} GB of preallocated arrays",
          file=sys.stderr)
    return trainer.run()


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
                        "--eval-every), or of its latest evaluation whose greedy episode cleared the level "
                        "(clear.msgpack) (default last)")
    parser.add_argument("--ensemble", nargs="+", metavar="PARAMS", help="play the mean of the Q-values of "
                        "these params files and PARAMS_OR_RUN_DIR's (a snapshot ensemble, jax_mario.learner.ensemble); "
                        "every member must be the same network")


def evaluate_parser() -> Parser:
    """evaluate.py's command line."""
    parser = Parser(prog="evaluate.py", description="Play saved params, or the random policy, on Super Mario "
                    "Bros; print the win rate, max x_pos and reward; optionally record the episodes.")
    add_source_flags(parser)
    parser.add_argument("--episodes", type=int, default=10, help="episodes to play (default 10)")
    parser.add_argument("--epsilon", type=float, default=0.0, help="exploration while playing (default 0)")
    parser.add_argument("--random", action="store_true", help="play the uniformly random policy instead")
    parser.add_argument("--record", metavar="FILE", help="write the episodes to FILE.gif or FILE.mp4, full size")
    parser.add_argument("--render", action="store_true", help="watch the episodes in a window, at the game's speed")
    parser.add_argument("--fps", type=float, default=60.0, help="with --render: frames a second (default 60, the NES's)")
    parser.add_argument("--world", type=int, choices=range(1, 9), help="world (default: the run's, or 1)")
    parser.add_argument("--stage", type=int, choices=range(1, 5), help="stage (default: the run's, or 1)")
    parser.add_argument("--actions", help="action set of a bare params file (default: paper)")
    parser.add_argument("--stall-steps", type=int, help="end an episode when x_pos has not grown for N steps")
    parser.add_argument("--trace", metavar="FILE.csv", help="write every step's x_pos, action and Q-values "
                        "(draw it with bin/plot.py --trace)")
    parser.add_argument("--sticky", type=float, default=0.0, metavar="P", help="play under sticky actions: at "
                        "every frame, with probability P, the previous frame's buttons repeat (Machado et al. "
                        "2018: 0.25; default 0, the paper's deterministic emulator)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the exploration (and sticky) draws (default 0)")
    parser.add_argument("--json", action="store_true", help="print the result as one JSON object")
    parser.add_argument("--save", action="store_true", help="also keep the result in RUN_DIR/evaluate.json, "
                        "by epsilon (bin/compare.py --metric eval_win_rate|eval_max_x reads it)")
    return parser


def check_evaluate_args(parser: Parser, args) -> None:
    """One line and exit 2 (parser.error) for evaluate.py's flags that contradict each other or are out
    of range, before anything is loaded or played."""
    if args.save and (args.random or args.source is None or not Path(args.source).is_dir()):
        parser.error("--save keeps the result in a run directory's evaluate.json: give RUN_DIR, not a params "
                     "file or --random")
    if args.save and any(getattr(args, k) is not None for k in ("world", "stage", "actions")):
        parser.error("--save keeps evaluations on the run's own level and actions: drop --world, --stage and "
                     "--actions")
    if args.params != "last" and (args.random or args.source is None or not Path(args.source).is_dir()):
        parser.error(f"--params {args.params} plays a run directory's {rundir.PARAMS_FILES[args.params]}: give RUN_DIR")
    if args.params != "last" and args.save:
        parser.error("--save keeps evaluations of the run's last params (bin/compare.py scores them): drop --save "
                     f"or --params {args.params}")
    if args.trace and args.random:
        parser.error("--trace needs params: the random policy has no Q-values")
    if (args.source is None) == (not args.random):
        parser.error("give PARAMS_OR_RUN_DIR, or --random (not both)")
    if args.episodes < 1 or not 0 <= args.epsilon <= 1:
        parser.error("--episodes must be >= 1 and --epsilon in [0, 1]")
    if args.record and Path(args.record).suffix.lower() not in (".gif", ".mp4"):
        parser.error(f"cannot record to {args.record}: valid formats are .gif, .mp4")
    if args.fps <= 0:
        parser.error(f"invalid --fps {args.fps}: must be > 0")
    if not 0 <= args.sticky < 1:
        parser.error(f"invalid --sticky {args.sticky}: a probability in [0, 1) (Machado et al.'s protocol: 0.25)")
    if args.ensemble and (args.random or args.save):
        parser.error("--ensemble plays the mean of several params: drop --random and --save (evaluate.json keeps "
                     "the run's own last params)")
    if args.sticky and args.save:
        parser.error("--save keeps evaluations of the run's own environment (bin/compare.py scores them): drop "
                     "--save or --sticky")


def evaluate_main(argv: list[str] | None = None) -> int:
    parser = evaluate_parser()
    args = parser.parse_args(argv)
    check_evaluate_args(parser, args)

    import json

    from jax_mario.learner.ensemble import load_policy
    from jax_mario.playback.episodes import Recorder, evaluate, write_trace
    from jax_mario.playback.window import NoDisplay, Sinks, Window, check_display
    from jax_mario.training.build import make_environment

    try:
        config, params_path, dueling = (Config(), None, None) if args.source is None \
            else params_source(Path(args.source), args.params)
        changes = {k: getattr(args, k) for k in ("world", "stage", "actions", "stall_steps")
                   if getattr(args, k) is not None}
        config = config.replace(**changes)
        if args.render:
            check_display()  # before anything is loaded or played
        env = make_environment(config, render_mode="rgb_array" if args.record or args.render else None,
                               sticky=args.sticky)
        params = None if args.random else load_policy(params_path, int(env.action_space.n), dueling, args.ensemble)
    except ValueError as e:
        parser.error(str(e))
    except (CheckpointError, NoDisplay, FileNotFoundError) as e:
        return fail(str(e))

    sinks = ([Recorder(args.record)] if args.record else []) + ([Window(f"jax-mario: {args.source or 'random'}",
                                                                         args.fps)] if args.render else [])
    recorder = Sinks(sinks) if sinks else None
    log = (lambda m: print(m, file=sys.stderr))
    trace = [] if args.trace else None
    try:
        result = evaluate(env, params, args.episodes, args.epsilon, args.seed, recorder, progress=log, trace=trace)
    finally:
        env.close()
        if recorder is not None:
            recorder.close()
    if trace is not None:
        write_trace(Path(args.trace), trace, env.get_action_meanings())
    result = rundir.with_settings(result, config, args.seed, args.source, args.record, args.sticky)
    if args.ensemble:
        result["ensemble"] = args.ensemble
    if args.save:
        print(f"saved to {rundir.save_evaluation(Path(args.source), result)}", file=sys.stderr)
    if args.json:
        print(json.dumps(result))
    else:
        who = "random policy" if args.random else f"{params_path} at epsilon {args.epsilon}"
        where = f"{config.world}-{config.stage}" + (f" under sticky actions p={args.sticky}" if args.sticky else "")
        print(f"{who}, {where}, {args.episodes} episodes: win rate "
              f"{100 * result['win_rate']:.0f} %, max x_pos mean {result['mean_max_x_pos']:.0f} / max "
              f"{result['max_max_x_pos']}, mean reward {result['mean_reward']:.1f}")
        if args.record:
            print(f"recorded to {args.record}")
        if not args.random and args.epsilon == 0 and not args.sticky and args.episodes > 1:
            print("note: at epsilon 0 the deterministic emulator replays the same episode each time")
    return 0


def perturb_main(argv: list[str] | None = None) -> int:
    parser = Parser(prog="perturb.py", description="One wrong action at each step of the greedy episode: which "
                    "lose it, and how soon; and the epsilon win rate they predict (jax_mario.playback.perturbation).")
    add_source_flags(parser)
    parser.add_argument("--every", type=int, default=1, help="branch at every K-th step of the path (default 1)")
    parser.add_argument("--horizon", type=int, help="cut a branch N steps after its wrong action (default: play "
                        "it to its end, which the predicted win rate needs)")
    parser.add_argument("--epsilon", type=float, default=0.02, help="the epsilon whose win rate is predicted "
                        "(default 0.02, the paper's)")
    parser.add_argument("--slots", type=int, default=16, help="branches played in lockstep (default 16)")
    parser.add_argument("--csv", metavar="FILE.csv", help="write one row per branch")
    parser.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    args = parser.parse_args(argv)
    if args.source is None:
        parser.error("give PARAMS_OR_RUN_DIR")
    for name, low in (("every", 1), ("horizon", 1), ("slots", 1)):
        if getattr(args, name) is not None and getattr(args, name) < low:
            parser.error(f"invalid --{name} {getattr(args, name)}: must be >= {low}")
    if not 0 <= args.epsilon <= 1:
        parser.error(f"invalid --epsilon {args.epsilon}: must be in [0, 1]")

    import json

    from jax_mario.learner.ensemble import load_policy
    from jax_mario.training.evaluation import Players
    from jax_mario.playback.perturbation import probe, summarize, write_rows

    try:
        config, params_path, dueling = params_source(Path(args.source), args.params)
        players = Players(config, args.slots)
        names = players.envs[0].get_action_meanings()
        params = load_policy(params_path, players.num_actions, dueling, args.ensemble)
    except ValueError as e:
        parser.error(str(e))
    except (CheckpointError, FileNotFoundError) as e:
        return fail(str(e))
    try:
        greedy, rows = probe(players, params, args.every, args.horizon,
                             progress=lambda m: print(m, file=sys.stderr))
    finally:
        players.close()
    if args.csv:
        write_rows(Path(args.csv), rows)
    result = summarize(greedy, rows, players.num_actions, args.every, args.epsilon, args.horizon)
    if args.json:
        print(json.dumps({**result, "source": args.source, "params": args.params, "ensemble": args.ensemble}))
        return 0
    print(f"{params_path}: greedy episode {'flag' if greedy['flag_get'] else 'no flag'} at max x_pos "
          f"{greedy['max_x_pos']} in {greedy['length']} steps; {result['branches']} branches (every {args.every}"
          f" step(s)): {100 * result['lost']:.1f} % of wrong actions lost the episode, "
          f"{100 * result['lost_within_quick']:.1f} % within {result['quick']} steps")
    print("  lost by action: " + ", ".join(f"{names[a]} {100 * v:.0f} %" for a, v in result["lost_by_action"].items()))
    if "predicted_win_rate" in result:
        print(f"  predicted win rate at epsilon {args.epsilon}: {100 * result['predicted_win_rate']:.1f} %")
    return 0
