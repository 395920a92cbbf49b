"""bin/plot.py: the figures and diagnostics of finished runs, from their logs (see plot.py and diagnostics.py).

Apart from the core's entry points (jax_mario.cli.common) because it is the analysis layer's: the
training and evaluation commands import nothing of the plots. Exit codes as jax_mario.cli.common's.
"""

from __future__ import annotations

import sys
from pathlib import Path

from jax_mario.cli.common import Parser, fail
from jax_mario.storage import rundir
from jax_mario.storage.files import FileError


def plot_main(argv: list[str] | None = None) -> int:
    parser = Parser(prog="plot.py", description="The paper's Figure 1 from runs (reward and win percentage "
                    "as moving averages over episodes, one line a variant), or a run's diagnostics.")
    parser.add_argument("paths", nargs="+", metavar="RUN_DIR", help="run directories (a trace CSV for --trace; "
                        "bin/evaluate.py --json results for --deaths of fresh episodes)")
    parser.add_argument("-o", "--output", default=None, help="image to write (.png, .pdf, .svg)")
    parser.add_argument("--window", type=int, default=None,
                        help="moving-average window in episodes (default 500 for Figure 1, 50 for --curves)")
    mode = parser.add_mutually_exclusive_group()
    mode.add_argument("--deaths", action="store_true", help="death map: where episodes end, over training, "
                      "under a strip of the level (made once by a search on the emulator, then cached); of "
                      "evaluate.py JSONs: where their lost episodes stopped, a row each")
    mode.add_argument("--curves", action="store_true", help="loss, |TD error|, mean Q, epsilon, max x_pos "
                      "over agent steps")
    mode.add_argument("--trace", action="store_true", help="Q-values and actions along an episode, from "
                      "bin/evaluate.py --trace FILE.csv")
    mode.add_argument("--evals", action="store_true", help="the evaluation curve: win rate and mean max x_pos of "
                      "the evaluations during training (--eval-every) against agent steps, a line per variant")
    mode.add_argument("--mosaic", action="store_true", help="the mosaic of greedy clears: a row of evenly spaced "
                      "frames from each recording given (evaluate.py --record W-S.gif), labelled with its name")
    parser.add_argument("--frames", type=int, default=4, help="with --mosaic: frames a row (default 4)")
    parser.add_argument("--until", type=int, metavar="STEPS", help="read the runs as if they had stopped at agent "
                        "step STEPS: only the episodes and evaluations logged by then (a longer run at 300k, say)")
    args = parser.parse_args(argv)
    name = ("deaths" if args.deaths else "curves" if args.curves else "trace" if args.trace else
            "evals" if args.evals else "mosaic" if args.mosaic else "figure1")
    output = Path(args.output or f"{name}.png")
    if args.window is not None and args.window < 1:
        parser.error("--window must be >= 1")
    if output.suffix.lower() not in (".png", ".pdf", ".svg"):
        parser.error(f"cannot write {output}: valid formats are .png, .pdf, .svg")
    if args.until is not None and (args.trace or args.until < 1):
        parser.error("--until must be >= 1 and reads run directories, not a --trace file")
    if name == "mosaic":
        return _mosaic(parser, [Path(p) for p in args.paths], output, args.frames)
    results = name == "deaths" and all(p.endswith(".json") for p in args.paths)
    if name not in ("figure1", "evals") and len(args.paths) != 1 and not results:
        parser.error(f"--{name} takes one path")

    try:
        if results:
            _loss_map([Path(p) for p in args.paths], output)
        elif name == "figure1":
            from jax_mario.analysis.plot import figure1

            window = args.window or 500
            for variant, c in figure1([Path(r) for r in args.paths], output, window, args.until).items():
                print(f"{variant}: {c['runs']} run(s), {c['episodes']} episodes, last {window}: reward "
                      f"{c['reward'][-1]:.0f}, wins {c['win_percent'][-1]:.1f} % (episodes from the level start; "
                      f"{c['restarted_left_out']} restarted left out)")
        elif name == "evals":
            from jax_mario.analysis.plot import evaluation_curves

            for variant, c in evaluation_curves([Path(r) for r in args.paths], output, until=args.until).items():
                print(f"{variant}: {c['runs']} run(s) to {c['agent_steps'][-1]:,.0f} agent steps; last point: win "
                      f"{c['win_percent'][-1]:.0f} %, mean max x_pos {c['mean_max_x'][-1]:.0f}; "
                      f"{len(c['greedy_clears'])} greedy clear(s)")
        else:
            message = _diagnose(name, Path(args.paths[0]), output, args.window, args.until)
            if message is not None:
                return fail(message)
    except FileError as e:
        return fail(str(e))
    print(f"wrote {output}")
    return 0


def _mosaic(parser, recordings: list[Path], output: Path, frames: int) -> int:
    """bin/plot.py --mosaic: the cleared stages' recordings as one PNG (jax_mario.analysis.mosaic)."""
    from jax_mario.analysis.mosaic import mosaic

    if output.suffix.lower() != ".png" or frames < 1:
        parser.error(f"--mosaic writes a .png (not {output.name}) of --frames >= 1 a row")
    missing = [str(p) for p in recordings if not p.is_file()]
    if missing:
        return fail(f"{missing[0]}: no such recording (make one with bin/evaluate.py --record FILE.gif)")
    try:
        height, width = mosaic(recordings, output, frames)
    except ValueError as e:
        return fail(str(e))
    print(f"wrote {output}: {len(recordings)} rows of {frames} frames, {width}x{height} pixels")
    return 0


def _loss_map(paths: list[Path], output: Path) -> None:
    """The death map of evaluate.py results (jax_mario.analysis.loss_map), under their level's strip."""
    from jax_mario.analysis.levelmap import cached_level_strip
    from jax_mario.analysis.loss_map import loss_map, read_result

    first = read_result(paths[0])  # a one-line FileError before the emulator draws the strip
    log = (lambda m: print(m, file=sys.stderr))
    strip = cached_level_strip(first["world"], first["stage"], paths[0].parent / ".level-cache", log,
                               paths[0].parent / ".demo-cache")
    for row in loss_map(paths, output, strip):
        print(f"{row['label']}: lost {row['lost']} of {row['episodes']}; most lost at x_pos (32-px bins, "
              f"episodes): {row['most_lost_at']}")


def _diagnose(name: str, path: Path, output: Path, window: int | None, until: int | None = None) -> str | None:
    """Draw one of plot.py's diagnostics; return an error message, or None."""
    from jax_mario.analysis import diagnostics

    if name == "trace":
        if not path.is_file():
            return f"{path}: no such trace file (write one with bin/evaluate.py --trace)"
        summary = diagnostics.policy_trace(path, output)
        print(f"{summary['steps']} steps; share of actions: {summary['action_share']}")
    elif name == "curves":
        last = diagnostics.training_curves(path, output, window or 50, until)
        print("last moving averages: " + ", ".join(f"{k} {v:.4g}" for k, v in last.items()))
    else:
        from jax_mario.analysis.levelmap import cached_level_strip

        config, strip = rundir.read_config(path), None
        if config.env == "mario":
            log = (lambda m: print(m, file=sys.stderr))
            strip = cached_level_strip(config.world, config.stage, path.parent / ".level-cache", log,
                                       path.parent / ".demo-cache")  # where training keeps its demonstration
        summary = diagnostics.death_map(path, output, strip, until=until)
        print(f"{summary['episodes']} episodes from the level start, {summary['flags']} flags "
              f"({summary['restarted_episodes']} restarted, {summary['restarted_flags']} of them at the flag); "
              f"most common end x_pos (32-px bins, episodes): {summary['most_common_end_x']}")
    return None
