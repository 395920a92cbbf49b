"""``bin/sweep.py``: a grid of runs on Ray (jax_mario.experiments.sweep); its flags are the grid's own, then
any train.py flag, shared by every trial."""

from __future__ import annotations

import signal
import sys
from pathlib import Path

from jax_mario.cli.common import Parser
from jax_mario.config import VARIANTS, add_config_flags
from jax_mario.experiments import grid
from jax_mario.experiments.grid import SweepError, grid_record, make_grid, parse_seeds
from jax_mario.experiments.sweep import (
    check_address,
    check_resources,
    run_grid,
    start_ray,
)
from jax_mario.presets import preset_names

PER_TRIAL = ("variant", "seed", "run_dir")  # the grid sets them


def build_parser() -> Parser:
    parser = Parser(prog="sweep.py", description="Train a grid of runs (variants x seeds) on Ray, on this machine "
                    "or a cluster; each trial is an ordinary run directory EXP_DIR/<variant>-seed<k>. Run the "
                    "same command again to finish a grid that was stopped.")
    parser.add_argument("exp_dir", metavar="EXP_DIR", help="the experiment's directory (on storage every node sees)")
    parser.add_argument("--variants", nargs="+", default=["ddqn"], choices=VARIANTS, metavar="VARIANT",
                        help=f"variants to train ({', '.join(VARIANTS)}; default ddqn)")
    parser.add_argument("--seeds", default="0", help="seeds: 0-4, 0,1,2 or 0-2,7 (default 0)")
    parser.add_argument("--preset", metavar="NAME", help=f"start every trial from a named set of settings "
                        f"({', '.join(preset_names())}); flags given explicitly win")
    parser.add_argument("--address", help="join a running Ray cluster (auto, or HOST:PORT); default: start a "
                        "private Ray on this machine sized to its cores")
    parser.add_argument("--cpus-per-trial", type=float, default=1.0, help="CPUs Ray reserves a trial (default 1)")
    parser.add_argument("--gpus-per-trial", type=float, default=0.0, help="GPUs Ray reserves a trial (default 0)")
    parser.add_argument("--max-concurrent", type=int, help="trials at once (default: as many as the cluster "
                        "has room for)")
    parser.add_argument("--max-failures", type=int, default=3, help="retries of a trial whose worker process "
                        "dies; each resumes from the trial's last checkpoint (default 3)")
    parser.add_argument("--report-every", type=float, default=30.0, help="seconds between progress reports "
                        "(default 30)")
    add_config_flags(parser)
    return parser


def parse(argv: list[str] | None) -> tuple:
    """The parsed flags, the grid's trials and its sweep.json record; bad flags exit 2 with one line."""
    parser = build_parser()
    args = parser.parse_args(argv)
    values = vars(args)
    own = {"exp_dir", "variants", "seeds", "preset", "address", "cpus_per_trial", "gpus_per_trial",
           "max_concurrent", "max_failures", "report_every"}
    explicit = {k: v for k, v in values.items() if k not in own}
    given = [k for k in PER_TRIAL if k in explicit]
    if given:
        flags = ", ".join("--" + k.replace("_", "-") for k in given)
        parser.error(f"the grid sets {flags} for each trial: use --variants, --seeds and EXP_DIR")
    if args.cpus_per_trial <= 0 or args.gpus_per_trial < 0:
        parser.error("--cpus-per-trial must be > 0 and --gpus-per-trial >= 0")
    if args.max_concurrent is not None and args.max_concurrent < 1:
        parser.error("--max-concurrent must be >= 1")
    if args.max_failures < 0 or args.report_every <= 0:
        parser.error("--max-failures must be >= 0 and --report-every > 0")
    try:
        seeds = parse_seeds(args.seeds)
        trials = make_grid(Path(args.exp_dir), args.variants, seeds, explicit, args.preset)
    except (SweepError, ValueError) as e:
        parser.error(str(e))
    return args, trials, grid_record(args.variants, seeds, explicit, args.preset)


def _interrupt(signum, frame):
    raise KeyboardInterrupt  # SIGTERM stops the grid as Ctrl-C does: the trials checkpoint


def main(argv: list[str] | None = None) -> int:
    args, trials, record = parse(argv)
    try:
        if args.address is not None:
            check_address(args.address)  # before anything is written
        grid.claim(Path(args.exp_dir), record)
        for t in trials:
            grid.status(t)  # a directory of another config is an error before anything starts
        ray = start_ray(args.address, None)
    except SweepError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    previous = signal.signal(signal.SIGTERM, _interrupt)
    try:
        check_resources(ray.nodes(), args.cpus_per_trial, args.gpus_per_trial)
        log = (lambda m: print(m, file=sys.stderr, flush=True))
        log(f"sweep: {len(trials)} trials in {args.exp_dir} on Ray {ray.__version__} "
            f"({ray.cluster_resources().get('CPU', 0):g} CPUs, {ray.cluster_resources().get('GPU', 0):g} GPUs)")
        return run_grid(ray, trials, args.cpus_per_trial, args.gpus_per_trial, args.max_concurrent,
                        args.max_failures, args.report_every, log)
    except SweepError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    finally:
        signal.signal(signal.SIGTERM, previous)
        ray.shutdown()
