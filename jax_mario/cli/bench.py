"""Benchmarks: figures and ratios against a reference measured in the same run.

The machines this runs on are noisy, so every figure comes with a reference taken
in the same process, rounds alternate between the contenders, and the best round
of each is kept (as ``timeit`` does): the ratio is what to read, not the absolute.
Here bin/bench.py's subcommands and flags; each benchmark lives in a module of its own
(env, throughput: actors, learner and train, checkpoint, learning).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from jax_mario.bench import throughput
from jax_mario.bench.emulator import bench_env, print_env
from jax_mario.cli.common import Parser, fail
from jax_mario.config import add_config_flags
from jax_mario.envs.actions import ACTION_SETS

SHOW = {"env": print_env, "actors": throughput.print_actors, "learner": throughput.print_learner,
        "train": throughput.print_train}


def _train_flags(parser) -> None:
    from jax_mario.config import ACTORS

    parser.add_argument("--num-envs", type=int, default=1, help="environments (default 1, the paper's)")
    parser.add_argument("--actors", choices=ACTORS, default="threads", help="how they run (default threads)")
    parser.add_argument("--train-every", type=int, default=1, help="agent steps per update (default 1, the paper's)")
    parser.add_argument("--steps", type=int, default=300, help="agent steps of each contender per round (default 300)")
    parser.add_argument("--rounds", type=int, default=2, help="alternating rounds (default 2)")


def _learn_flags(parser) -> None:
    from jax_mario.presets import preset_names

    parser.add_argument("--preset", metavar="NAME", help=f"train with a named preset ({', '.join(preset_names())}) "
                        "instead of the benchmark's own settings (LEARN_SETTINGS)")
    parser.add_argument("--seeds", metavar="K,K,...", help="seeds to train, comma-separated (default: --seed)")
    parser.add_argument("--run-root", metavar="DIR", default="runs/bench-learn",
                        help="seed K's run goes to DIR/<preset or 'learn'>-seed<K> (default runs/bench-learn)")
    parser.add_argument("--fresh-episodes", type=int, default=100,
                        help="after training, episodes at --eval-epsilon of the last params and of the best "
                        "snapshot, on draws of their own, and of the random policy (default 100)")
    parser.add_argument("--sticky", type=float, default=0.25, metavar="P",
                        help="then the best snapshot's (else the last params') fresh episodes again under sticky "
                        "actions, Machado et al. 2018: each frame repeats the previous buttons with probability P "
                        "(default 0.25, their protocol; 0: none)")
    parser.add_argument("--record", metavar="FILE", help="record the first seed's greedy episode, of its best "
                        "snapshot if it has one (.gif/.mp4)")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--no-progress", action="store_true", help="no training progress bar")
    add_config_flags(parser)


def _learn(args: dict, parser, log, as_json: bool) -> int:
    """bench.py learn: check the flags, train or continue every seed, print the report."""
    from pathlib import Path

    from jax_mario.bench import learn_report, learning
    from jax_mario.bench.runs import LearnError, parse_seeds

    total = args.pop("total_steps", 100_000)
    preset, seeds, run_root = args.pop("preset"), args.pop("seeds"), args.pop("run_root")
    episodes, record, sticky = args.pop("fresh_episodes"), args.pop("record"), args.pop("sticky")
    progress_bar = not args.pop("no_progress")
    if "run_dir" in args:
        parser.error("bench learn puts each seed's run in --run-root DIR/<preset or 'learn'>-seed<K>: "
                     "pass --run-root, not --run-dir")
    if seeds is not None and "seed" in args:
        parser.error("give --seeds or --seed, not both")
    if episodes < 1:
        parser.error(f"invalid --fresh-episodes {episodes}: must be >= 1")
    if not 0 <= sticky < 1:
        parser.error(f"invalid --sticky {sticky}: a probability in [0, 1)")
    if record and Path(record).suffix.lower() not in (".gif", ".mp4"):
        parser.error(f"cannot record to {record}: valid formats are .gif, .mp4")
    try:
        seed_list = parse_seeds(seeds) if seeds is not None else [args.pop("seed", 0)]
        command, runs = learning.plan_seeds(preset, total, args, seed_list, Path(run_root))
    except ValueError as e:
        parser.error(str(e))
    except LearnError as e:
        return fail(str(e))
    try:
        res = learning.bench_learn(command, runs, preset, episodes, record, log, progress_bar, sticky)
    except LearnError as e:
        return fail(str(e))
    if res is None:  # a signal stopped training, with a checkpoint: the same command continues
        return 0
    if as_json:
        print(json.dumps(res))
    else:
        learn_report.print_learn(res)
    return 0


def _demo_share(args: dict, parser, as_json: bool) -> int:
    from jax_mario.bench import demo_share
    from jax_mario.storage.files import FileError

    if not args["bonus"] >= 0:
        parser.error(f"invalid --bonus {args['bonus']}: must be >= 0")
    try:
        res = demo_share.measure(Path(args["run_dir"]), args["bonus"])
    except (ValueError, FileError) as e:
        return fail(str(e))
    print(json.dumps(res)) if as_json else demo_share.print_demo_share(res)
    return 0


def _stages(args: dict, parser, log, as_json: bool) -> int:
    from jax_mario.bench import stages

    try:
        todo = stages.parse_stages(args["stages"])
    except ValueError as e:
        parser.error(str(e))
    if not args["max_seconds"] > 0:
        parser.error(f"invalid --max-seconds {args['max_seconds']}: must be > 0")
    rows = stages.search_stages(todo, Path(args["cache"]), args["max_seconds"], log, actions=args["actions"])
    print(json.dumps({"stages": rows, "found": sum(r["flag"] for r in rows)})) if as_json else stages.print_stages(rows)
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = Parser(prog="bench.py", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="which", required=True,
                                metavar="{env,actors,learner,train,all,learn,checkpoint,demo-share,stages}")
    p_env = sub.add_parser("env", help="emulator pipeline frames/s against the raw emulator")
    p_env.add_argument("--steps", type=int, default=1500, help="agent steps per round (default 1500)")
    p_env.add_argument("--rounds", type=int, default=3, help="alternating rounds (default 3)")
    p_env.add_argument("--seed", type=int, default=0)
    p_env.add_argument("--no-stock", action="store_true", help="skip the stock Gymnasium stack")
    p_env.add_argument("--json", action="store_true", help="print one JSON object")
    p_actors = sub.add_parser("actors", help="N environments in parallel (threads, processes) against one")
    p_actors.add_argument("--num-envs", type=int, default=2, help="environments (default 2)")
    p_actors.add_argument("--steps", type=int, default=600, help="agent steps of each contender (default 600)")
    p_actors.add_argument("--json", action="store_true", help="print one JSON object")
    p_learner = sub.add_parser("learner", help="updates/s, replay sampling share, K updates per call")
    p_learner.add_argument("--calls", type=int, default=20, help="updates per round at batch 32 (default 20)")
    p_learner.add_argument("--updates-per-call", type=int, default=8, help="K for the scan figure (default 8)")
    p_learner.add_argument("--json", action="store_true", help="print one JSON object")
    p_train = sub.add_parser("train", help="the training loop's agent steps/s against min(actors, learner)")
    _train_flags(p_train)
    p_train.add_argument("--json", action="store_true", help="print one JSON object")
    p_all = sub.add_parser("all", help="env, actors, learner and train, with their default settings")
    p_all.add_argument("--json", action="store_true", help="print one JSON object")
    p_learn = sub.add_parser("learn", help="train on 1-1 for one or more seeds, then each trained policy "
                             "against random; run again, it continues or skips the training done")
    _learn_flags(p_learn)
    p_ckpt = sub.add_parser("checkpoint", help="an incremental checkpoint against a full rewrite of the state")
    p_ckpt.add_argument("--buffer-size", type=int, default=1_000_000, help="transitions (default 1,000,000)")
    p_ckpt.add_argument("--replay", choices=("frames", "stacks"), default="frames", help="layout (default frames)")
    p_ckpt.add_argument("--new-steps", type=int, default=25_000, help="agent steps between the two (default 25,000)")
    p_ckpt.add_argument("--dir", help="where to write them (default: a temporary directory)")
    p_ckpt.add_argument("--json", action="store_true", help="print one JSON object")
    p_stages = sub.add_parser("stages", help="the demonstration's search on a list of stages: a table of which "
                              "have a path to their end, its length, the search's time and the furthest x_pos")
    p_stages.add_argument("stages", nargs="+", metavar="STAGE", help="W-S (1-2), a world W (all four of it), or all")
    p_stages.add_argument("--cache", default="runs/.demo-cache", metavar="DIR", help="the demonstration cache, "
                          "read and written (default runs/.demo-cache: the one bin/train.py --run-dir runs/NAME reads)")
    p_stages.add_argument("--max-seconds", type=float, default=1800.0, metavar="S",
                          help="each search's time limit (default 1800)")
    p_stages.add_argument("--actions", choices=tuple(ACTION_SETS), default="paper",
                          help="the action set searched (default paper; complex has left and down, a row of its own)")
    p_stages.add_argument("--json", action="store_true", help="print one JSON object")
    p_share = sub.add_parser("demo-share", help="the share of every batch DQfD's priority bonus would give a run's "
                             "demonstration at its checkpoint, against the fixed --demo-share it trained with")
    p_share.add_argument("run_dir", metavar="RUN_DIR", help="a run trained with --demo and --priority")
    p_share.add_argument("--bonus", type=float, default=1.0, help="DQfD's eps_d (default 1.0)")
    p_share.add_argument("--json", action="store_true", help="print one JSON object")
    args = vars(parser.parse_args(argv))
    which, as_json = args.pop("which"), args.pop("json")
    log = (lambda msg: print(msg, file=sys.stderr)) if as_json else print
    from jax_mario.training.devices import reserve_acting_device

    reserve_acting_device()  # before any JAX operation, as bin/train.py
    if which == "all":
        results = {}
        for name, run in (("env", bench_env), ("actors", throughput.bench_actors),
                          ("learner", throughput.bench_learner), ("train", throughput.bench_train)):
            log(f"{name} benchmark ...")
            results[name] = run(progress=log)
            if not as_json:
                SHOW[name](results[name])
        if as_json:
            print(json.dumps({**results, "ratio": {name: r["ratio"] for name, r in results.items()}}))
        return 0
    if which == "learn":
        return _learn(args, parser, log, as_json)
    if which == "demo-share":
        return _demo_share(args, parser, as_json)
    if which == "stages":
        return _stages(args, parser, log, as_json)
    if which == "checkpoint":
        if args["buffer_size"] < 1 or args["new_steps"] < 1:
            parser.error("--buffer-size and --new-steps must be >= 1")
        from jax_mario.bench import checkpoint_writes as ckpt

        try:
            res = ckpt.bench_checkpoint(args["buffer_size"], args["replay"], args["new_steps"], args["dir"], log)
        except MemoryError as e:
            return fail(str(e))
        print(json.dumps(res)) if as_json else ckpt.print_checkpoint(res)
        return 0
    if which == "env":
        if args["steps"] < 1 or args["rounds"] < 1:
            parser.error("--steps and --rounds must be >= 1")
        res = bench_env(args["steps"], args["rounds"], args["seed"], stock=not args["no_stock"], progress=log)
    elif which == "learner":
        if args["calls"] < 1 or args["updates_per_call"] < 2:
            parser.error("--calls must be >= 1 and --updates-per-call >= 2")
        res = throughput.bench_learner(args["calls"], args["updates_per_call"], progress=log)
    elif which == "actors":
        if args["num_envs"] < 2 or args["steps"] < 10:
            parser.error("--num-envs must be >= 2 and --steps >= 10")
        res = throughput.bench_actors(args["num_envs"], args["steps"], progress=log)
    else:
        if args["num_envs"] < 1 or args["train_every"] < 1 or args["steps"] < 20 or args["rounds"] < 1:
            parser.error("--num-envs, --train-every and --rounds must be >= 1, --steps >= 20")
        res = throughput.bench_train(args["num_envs"], args["actors"], args["train_every"], args["steps"],
                                     args["rounds"], progress=log)
    if as_json:
        print(json.dumps(res))
    else:
        SHOW[which](res)
    return 0
