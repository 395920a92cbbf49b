"""``bin/export.py RUN_DIR --params best --out models/NAME.msgpack``: a run's params as a shipped agent,
its config beside it (jax_mario.storage.shipped)."""

from __future__ import annotations

from pathlib import Path

from jax_mario.cli.common import Parser, fail
from jax_mario.storage import rundir
from jax_mario.storage.files import FileError
from jax_mario.storage.shipped import config_path, export


def export_main(argv: list[str] | None = None) -> int:
    """bin/export.py: a run's params as a shipped agent."""
    parser = Parser(prog="export.py", description="Copy a run's params to a file of their own, with the config "
                    "they need beside it as JSON (bin/evaluate.py plays it).")
    parser.add_argument("run_dir", metavar="RUN_DIR", help="a run directory")
    parser.add_argument("--params", choices=tuple(rundir.PARAMS_FILES), default="best",
                        help="its best evaluation's params (best.msgpack), its latest greedy clear's "
                        "(clear.msgpack), its last, or their moving average (average.msgpack) (default best)")
    parser.add_argument("--ensemble", nargs="+", metavar="PARAMS", help="params files of the same network "
                        "(the run's snapshots) to stack with them: the agent plays their mean Q-values "
                        "(jax_mario.learner.ensemble)")
    parser.add_argument("--figures", nargs="+", metavar="EVAL.json", help="bin/evaluate.py --json results of "
                        "these very params (checked by their params_sha256) to record in the JSON beside them")
    parser.add_argument("--float16", action="store_true", help="write the params at half precision, half the bytes "
                        "(read back as float32; check the agent's figures on the file written)")
    parser.add_argument("--out", required=True, metavar="FILE.msgpack", help="where to write them")
    args = parser.parse_args(argv)
    if Path(args.out).suffix != ".msgpack":
        parser.error(f"invalid --out {args.out}: the params file's name ends in .msgpack")
    try:
        record = export(Path(args.run_dir), args.params, Path(args.out), [Path(p) for p in args.ensemble or ()],
                        [Path(p) for p in args.figures or ()], args.float16)
    except FileError as e:
        return fail(str(e))
    print(f"{args.out} (and {config_path(Path(args.out))}): {args.params} params of {args.run_dir}, "
          f"{record['model']['agent_steps']} agent steps"
          + (f", stacked with {len(args.ensemble)} more" if args.ensemble else "")
          + (", at float16" if args.float16 else "") + (f", with {len(args.figures)} figures" if args.figures else ""))
    return 0
