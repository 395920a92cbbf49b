"""``bin/perturb.py``: the perturbation probe, one wrong action at every k-th step of the greedy path
(jax_mario.playback.perturbation).

Exit codes: 0 done (or stopped by a signal with a checkpoint), 1 a run-time error (a bad or
mismatched file, a non-finite loss), 2 invalid flags.
"""

from __future__ import annotations

import sys
from pathlib import Path

from jax_mario.cli.common import Parser, add_source_flags, fail, params_source
from jax_mario.storage.files import FileError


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

    from jax_mario.playback.perturbation import probe, summarize, write_rows
    from jax_mario.storage.shipped import load_policy
    from jax_mario.training.build import num_actions
    from jax_mario.training.evaluation import Players

    try:
        config, params_path, dueling = params_source(Path(args.source), args.params)
        # The params first: a bad file fails before the emulators start.
        params = load_policy(params_path, num_actions(config), dueling, args.ensemble)
        players = Players(config, args.slots)
        names = players.envs[0].get_action_meanings()
    except ValueError as e:
        parser.error(str(e))
    except (FileError, FileNotFoundError) as e:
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
