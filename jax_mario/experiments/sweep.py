"""A grid of training runs on Ray, on this machine or a cluster (``bin/sweep.py``: jax_mario.cli.sweep).

Why Ray tasks and not Ray Tune: every trial is already a resumable training run whose run
directory is its whole state (jax_mario.experiments.grid), so Tune's own checkpoints, experiment state
and its pandas/pyarrow dependencies would be a second copy of what the run directory says.
A Ray task per trial is enough: ``max_retries`` runs it again when its worker process dies
(a killed process, a lost node), and the retry resumes from the trial's last checkpoint
with the project's exact resume, so it ends with the params of a run that never failed.
Each task runs in a fresh worker process (``max_calls=1``): no JAX state or replay memory
is carried from one trial to the next. Killing the driver stops the local Ray with it;
the same command again skips finished trials and resumes the others.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import socket
import time
from pathlib import Path

from jax_mario.experiments import grid
from jax_mario.experiments.grid import SweepError, Trial

# How long the driver waits for interrupted trials to write their checkpoints before stopping Ray.
GRACE_S = 60


def run_trial(trial: Trial) -> dict:
    """Train one trial to its budget in this process, resuming from its checkpoint if it has one.

    Its output goes to ``train.log`` in the run directory, and ``trial.json`` says which attempt
    runs it where. An exclusive lock on the run directory keeps a retry from writing beside a
    dying attempt. Returns the Trainer's exit code and the trial's status afterwards.
    """
    from jax_mario.training.devices import reserve_acting_device
    from jax_mario.training.trainer import Trainer

    reserve_acting_device()
    run_dir = Path(trial.config.run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    with open(run_dir / ".lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        state = grid.status(trial)
        if state == "done":
            return {"name": trial.name, "exit": 0, "status": "done"}
        attempt = grid.read_trial(run_dir).get("attempt", 0) + 1
        grid.write_trial(run_dir, attempt=attempt, pid=os.getpid(), host=socket.gethostname(), state="running")
        if state == "new":  # a directory without a checkpoint holds nothing to go on from
            for name in ("config.json", "episodes.csv"):
                (run_dir / name).unlink(missing_ok=True)
        with open(run_dir / "train.log", "a") as log, contextlib.redirect_stdout(log), \
                contextlib.redirect_stderr(log):
            print(f"-- attempt {attempt}, pid {os.getpid()} on {socket.gethostname()}: {state}", flush=True)
            resume = state == "continue"
            trainer = Trainer(grid.resumed_config(trial) if resume else trial.config, run_dir, resume=resume,
                              progress_bar=False, preset=trial.preset)
            outcome = trainer.run()
            code = outcome.exit_code
            print(f"-- {outcome.reason} at agent step {outcome.steps} (episode {outcome.episodes})"
                  + (f": {outcome.detail}" if outcome.detail else ""), flush=True)
        after = grid.status(trial)
        grid.write_trial(run_dir, attempt=attempt, pid=os.getpid(), host=socket.gethostname(), state=after)
        return {"name": trial.name, "exit": code, "status": after}


def check_address(address: str, timeout: float = 5.0) -> None:
    """SweepError unless ``address`` is ``auto`` or a HOST:PORT that accepts a TCP connection within
    ``timeout`` seconds: Ray itself retries an unreachable address for minutes."""
    if address == "auto":
        return
    host, _, port = address.rpartition(":")
    if not host or not port.isdigit():
        raise SweepError(f"invalid --address {address!r}: give HOST:PORT (the head node's GCS port, 6379 by "
                         "default) or auto")
    try:
        socket.create_connection((host, int(port)), timeout=timeout).close()
    except OSError as e:
        raise SweepError(f"no Ray cluster answers at {address} ({e.strerror or e}): check that `ray start --head "
                         f"--port {port}` runs on {host} and that the port is open, or leave out --address to run "
                         "on this machine") from None


def start_ray(address: str | None, cpus: int | None):
    """Join the cluster at ``address``, or start a private Ray on this machine (no dashboard,
    no usage statistics) sized to ``cpus`` or its cores."""
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
    import ray

    if address is None:
        ray.init(address="local", num_cpus=cpus or os.cpu_count(), include_dashboard=False,
                 log_to_driver=False, object_store_memory=100 * 2**20, configure_logging=False)
    else:
        try:
            ray.init(address=address, log_to_driver=False, configure_logging=False)
        except ConnectionError as e:  # auto with no cluster running
            raise SweepError(f"no Ray cluster at --address {address}: {str(e).splitlines()[0]}") from None
    return ray


def check_resources(nodes: list[dict], cpus: float, gpus: float) -> None:
    """SweepError unless some live node of ``ray.nodes()`` holds a trial's CPUs and GPUs: Ray
    would otherwise queue the trial forever."""
    alive = [n.get("Resources", {}) for n in nodes if n.get("Alive", True)]
    best_cpu = max((r.get("CPU", 0) for r in alive), default=0)
    best_gpu = max((r.get("GPU", 0) for r in alive), default=0)
    if not any(r.get("CPU", 0) >= cpus and r.get("GPU", 0) >= gpus for r in alive):
        raise SweepError(f"a trial asks for {cpus:g} CPUs and {gpus:g} GPUs, but the largest node of the cluster "
                         f"has {best_cpu:g} CPUs and {best_gpu:g} GPUs: lower --cpus-per-trial/--gpus-per-trial")


def progress_lines(trials: list[Trial], states: dict[str, str]) -> list[str]:
    """A line a trial (state, agent steps, recent max x_pos, flags from the start), then the grid's."""
    lines, steps, budget = [], 0, 0
    for t in trials:
        s = grid.summary(t)
        steps, budget = steps + s["steps"], budget + (t.config.total_steps or 0)
        x = "-" if s["recent_max_x"] is None else f"{s['recent_max_x']:.0f}"
        total = f"/{t.config.total_steps:,}" if t.config.total_steps else ""
        retry = f", attempt {s['attempt']}" if s["attempt"] > 1 else ""
        lines.append(f"  {t.name:<22} {states[t.name]:<9} {s['steps']:>9,}{total} steps  recent max x_pos {x:>5}  "
                     f"flags {s['flags']}{retry}")
    count = {k: sum(v == k for v in states.values()) for k in ("done", "running", "queued", "failed")}
    shown = ", ".join(f"{v} {k}" for k, v in count.items())
    of = f" of {budget:,}" if budget else ""
    lines.append(f"grid: {len(trials)} trials: {shown}; {steps:,}{of} agent steps")
    return lines


def run_grid(ray, trials: list[Trial], cpus: float, gpus: float, max_concurrent: int | None,
             max_failures: int, report_every: float, log=print) -> int:
    """Run every unfinished trial as a Ray task; return 0 when all are done, 1 if any failed.

    Ctrl-C (or SIGTERM) interrupts the running trials, which checkpoint and stop like a
    train.py run; the same command later resumes them.
    """
    task = ray.remote(num_cpus=cpus, num_gpus=gpus, max_retries=max_failures, max_calls=1)(run_trial)
    states = {t.name: grid.status(t) for t in trials}
    queue = [t for t in trials if states[t.name] != "done"]
    states.update({t.name: "queued" for t in queue})
    running: dict = {}
    failures: list[str] = []
    limit = max_concurrent or len(queue) or 1
    last = 0.0
    try:
        while queue or running:
            while queue and len(running) < limit:
                t = queue.pop(0)
                running[task.remote(t)] = t
                states[t.name] = "running"
            ready, _ = ray.wait(list(running), num_returns=1, timeout=report_every)
            for ref in ready:
                t = running.pop(ref)
                try:
                    result = ray.get(ref)
                except Exception as e:  # the trial raised, or its retries are spent
                    result = {"exit": 1, "status": "failed", "error": str(e).strip().splitlines()[-1]}
                done = result["exit"] == 0 and result["status"] == "done"
                states[t.name] = "done" if done else "failed"
                if not done:
                    failures.append(f"{t.name}: {result.get('error') or 'exit ' + str(result['exit'])} "
                                    f"(log: {Path(t.config.run_dir) / 'train.log'})")
            if ready or time.monotonic() - last >= report_every:
                log("\n".join(progress_lines(trials, states)))
                last = time.monotonic()
    except KeyboardInterrupt:
        log(f"interrupted: stopping {len(running)} running trials at their next checkpoint; run the same "
            "command again to resume them")
        for ref in running:
            ray.cancel(ref)  # a KeyboardInterrupt in the task: the Trainer checkpoints and returns
        ray.wait(list(running), num_returns=len(running), timeout=GRACE_S)
        return 130
    for line in failures:
        log(f"failed: {line}")
    return 1 if failures else 0
