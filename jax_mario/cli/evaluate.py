"""``bin/evaluate.py``: play saved params (a run's, a shipped agent's, an ensemble's) or the random
policy from the level start: win rate, recordings, a window, the policy trace.

Exit codes: 0 done (or stopped by a signal with a checkpoint), 1 a run-time error (a bad or
mismatched file, a non-finite loss), 2 invalid flags.
"""

from __future__ import annotations

import sys
from pathlib import Path

from jax_mario.cli.common import Parser, add_source_flags, fail, params_source
from jax_mario.config import Config
from jax_mario.storage import rundir
from jax_mario.storage.files import FileError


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
    parser.add_argument("--fps", type=float, default=60.0, help="with --render: frames a second "
                        "(default 60, the NES's)")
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
    parser.add_argument("--envs", type=int, metavar="N", help="play N environments in lockstep, a thread each, every "
                        "episode on draws of its own, so the figures do not depend on N (issue 37's protocol; "
                        "default: one environment, the draws of the figures before it)")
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
    if args.envs is not None and (args.envs < 1 or args.record or args.render or args.trace):
        parser.error(f"invalid --envs {args.envs}: must be >= 1, without --record, --render or --trace (they "
                     "follow one environment)")
    if args.sticky and args.save:
        parser.error("--save keeps evaluations of the run's own environment (bin/compare.py scores them): drop "
                     "--save or --sticky")


def evaluate_main(argv: list[str] | None = None) -> int:
    parser = evaluate_parser()
    args = parser.parse_args(argv)
    check_evaluate_args(parser, args)

    import json

    from jax_mario.playback.episodes import Recorder, evaluate, write_trace
    from jax_mario.playback.window import NoDisplay, Sinks, Window, check_display
    from jax_mario.storage.shipped import load_policy, params_digest
    from jax_mario.training.build import make_environment, num_actions

    try:
        config, params_path, dueling = (Config(), None, None) if args.source is None \
            else params_source(Path(args.source), args.params)
        changes = {k: getattr(args, k) for k in ("world", "stage", "actions", "stall_steps")
                   if getattr(args, k) is not None}
        config = config.replace(**changes)
        if args.render:
            check_display()  # before anything is loaded or played
        # The params first: a bad file fails before the emulator starts.
        params = None if args.random else load_policy(params_path, num_actions(config), dueling, args.ensemble)
        env = make_environment(config, render_mode="rgb_array" if args.record or args.render else None,
                               sticky=args.sticky)
    except ValueError as e:
        parser.error(str(e))
    except (FileError, NoDisplay, FileNotFoundError) as e:
        return fail(str(e))

    sinks = ([Recorder(args.record)] if args.record else []) + ([Window(f"jax-mario: {args.source or 'random'}",
                                                                         args.fps)] if args.render else [])
    recorder = Sinks(sinks) if sinks else None

    def log(message: str) -> None:
        print(message, file=sys.stderr)

    trace = [] if args.trace else None
    try:
        if args.envs is not None:
            result = evaluate_in_lockstep(config, params, args, log)
        else:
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
    if params is not None:  # which params these figures are of (bin/export.py --figures checks it)
        result["params_sha256"] = params_digest(params)
    if args.save:
        print(f"saved to {rundir.save_evaluation(Path(args.source), result)}", file=sys.stderr)
    if args.json:
        print(json.dumps(result))
    else:
        who = "random policy" if args.random else f"{params_path} at epsilon {args.epsilon}"
        where = f"{config.world}-{config.stage}" + (f" under sticky actions p={args.sticky}" if args.sticky else "")
        lo, hi = result["win_rate_ci"]
        print(f"{who}, {where}, {args.episodes} episodes: win rate "
              f"{100 * result['win_rate']:.0f} % (95 % Wilson interval {100 * lo:.0f}-{100 * hi:.0f} %), "
              f"max x_pos mean {result['mean_max_x_pos']:.0f} / max {result['max_max_x_pos']}, "
              f"mean reward {result['mean_reward']:.1f}")
        if args.record:
            print(f"recorded to {args.record}")
        if not args.random and args.epsilon == 0 and not args.sticky and args.episodes > 1:
            print("note: at epsilon 0 the deterministic emulator replays the same episode each time")
    return 0


LOCKSTEP_STREAM = 3  # the draws of evaluate.py --envs, apart from training's evaluations (1, 2)


def evaluate_in_lockstep(config: Config, params, args, log) -> dict:
    """``args.episodes`` at ``args.epsilon`` (the random policy without params) on ``args.envs`` environments
    in lockstep (jax_mario.training.evaluation.Players): episode j draws from (seed, LOCKSTEP_STREAM, j)."""
    import time

    from jax_mario.playback.episodes import summarize
    from jax_mario.training.evaluation import Players

    players = Players(config, args.envs, sticky=args.sticky)
    try:
        start = time.perf_counter()
        epsilons = [1.0 if params is None else args.epsilon] * args.episodes
        every = max(1, args.episodes // 10)  # ten lines for a long evaluation, one per episode for a short one
        reported = [0]

        def progress(done: int, wins: int) -> None:
            if done // every > reported[0] // every or done == args.episodes:
                reported[0] = done
                log(f"episode {done}/{args.episodes}: {wins} won ({100 * wins / done:.0f} %), "
                    f"{time.perf_counter() - start:.0f} s")

        rows = players.play(params, epsilons, (args.seed, LOCKSTEP_STREAM), progress)
    finally:
        players.close()
    log(f"{args.episodes} episodes on {args.envs} environments in {time.perf_counter() - start:.0f} s")
    return {"policy": "random" if params is None else "params", "epsilon": None if params is None else args.epsilon,
            **summarize(rows), "envs": args.envs}
