"""The Figure 1 grid (tasks x methods x seeds) as independent runs: a local process pool, or Ray tasks."""

from __future__ import annotations

import dataclasses
import json
import multiprocessing
import os
import shutil
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

from sb3_boos.run_folder import is_finished
from sb3_boos.training import TIMING_FILE, RunConfig, estimate_disk, format_bytes, make_config, train

BACKENDS = ("local", "ray")


def grid(tasks: Sequence[str], methods: Sequence[str], seeds: int, out: str | Path, **config_kwargs: Any) -> list[RunConfig]:
    """The checked configuration of every run of the grid (all errors raised before any run starts)."""
    return [
        make_config(
            env_id,
            method,
            log_folder=str(out),
            progress_bar=False,
            verbose=0,
            seed=seed,
            announce=(env_id, method, seed) == (tasks[0], methods[0], 0),
            **config_kwargs,
        )  # fmt: skip
        for env_id in tasks
        for method in methods
        for seed in range(seeds)
    ]


def available_cores() -> int:
    """CPU cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def describe_grid_disk(configs: Sequence[RunConfig], jobs: int = 1) -> str:
    """One line: the disk the grid needs at most (``jobs`` runs with their checkpoints, the others' models)."""
    if not configs:
        return "disk: nothing to run"
    estimates = [estimate_disk(c) for c in configs]
    running = sorted((e["peak"] - e["models"] for e in estimates), reverse=True)[: max(jobs, 1)]
    peak = sum(running) + sum(e["models"] for e in estimates)
    folder = Path(configs[0].log_folder)
    while not folder.exists():
        folder = folder.parent
    return (f"disk: {len(configs)} runs, {max(jobs, 1)} at a time, need up to {format_bytes(peak)} at once (checkpoints "
            f"of the running ones, models of all; finished runs drop their checkpoints); "
            f"{format_bytes(shutil.disk_usage(folder).free)} free on {folder}")  # fmt: skip


def timed_runs(folders: Sequence[str | Path]) -> list[tuple[dict[str, Any], float]]:
    """``(config.json, wall seconds)`` of every finished, never-resumed run under ``folders``."""
    found = []
    for folder in folders:
        for timing_path in sorted(Path(folder).glob(f"*/*/seed_*/{TIMING_FILE}")):
            try:
                timing = json.loads(timing_path.read_text())
                config = json.loads((timing_path.parent / "config.json").read_text())
            except (OSError, ValueError):
                continue  # an unreadable record times nothing
            if not timing.get("resumed", True) and is_finished(timing_path.parent):
                found.append((config, float(timing["wall_seconds"])))
    return found


def _as_record(config: RunConfig) -> dict[str, Any]:
    """``config`` as its ``config.json`` reads back (tuples as lists, paths as text)."""
    return json.loads(json.dumps(dataclasses.asdict(config), default=str))


def _same_settings(mine: dict[str, Any], record: dict[str, Any]) -> bool:
    return all(record.get(k) == mine[k] for k in ("env_id", "method", "hyperparams", "n_eval_episodes", "eval_freq"))


def _suite(env_id: str) -> str:
    return env_id.split("/")[-1].split("-")[0]  # "BOOS/mw-box-close-v0" -> "mw"


def _same_suite_and_budget(config: RunConfig, record: dict[str, Any]) -> bool:
    """Another task of the same suite, same method, steps and evaluation: a fair stand-in for an untimed task."""
    return (_suite(record.get("env_id", "")) == _suite(config.env_id) and record.get("method") == config.method
            and (record.get("hyperparams") or {}).get("n_timesteps") == config.n_timesteps
            and record.get("n_eval_episodes") == config.n_eval_episodes)  # fmt: skip


def describe_grid_time(configs: Sequence[RunConfig], jobs: int = 1, reference: Sequence[str | Path] = ()) -> str:
    """One line: how long the unfinished runs will take, from the wall time of finished runs with the same settings
    (same env, method, hyperparameters and evaluation) in the grid's folder or ``reference`` folders, or else of
    another task of the same suite with the same method, steps and evaluation."""
    pending = [c for c in configs if not is_finished(c.run_dir)]
    if not pending:
        return "time: every run is finished"
    runs = lambda n: f"{n} run{'' if n == 1 else 's'}"  # noqa: E731
    folders = {Path(c.log_folder) for c in pending} | {Path(f) for f in reference}
    records = timed_runs(sorted(folders))
    estimates, untimed, stand_ins, used = [], 0, 0, set()
    for config in pending:
        mine = _as_record(config)
        matching = [i for i, (record, _) in enumerate(records) if _same_settings(mine, record)]
        if not matching:
            matching = [i for i, (record, _) in enumerate(records) if _same_suite_and_budget(config, record)]
            stand_ins += bool(matching)
        used.update(matching)
        walls = [records[i][1] for i in matching]
        if walls:
            estimates.append(sum(walls) / len(walls))
        else:
            untimed += 1
    if not estimates:
        return (f"time: {runs(len(pending))} to go; no finished run with the same settings to time them by (each is "
                f"{pending[0].n_timesteps:,} agent steps)")  # fmt: skip
    # Runs of one grid cost about the same: the longest worker's share is near the total over the workers.
    minutes = sum(estimates) / max(min(jobs, len(pending)), 1) / 60
    hours, rest = divmod(round(minutes), 60)
    duration = f"{hours} h {rest} min" if hours else f"{rest} min"
    note = f"; {stand_ins} timed by another task of their suite" if stand_ins else ""
    note += f"; {runs(untimed)} more with no timed run to go by" if untimed else ""
    return (
        f"time: {len(estimates)} of {runs(len(pending))} to go take about {duration} with {max(jobs, 1)} at a time "
        f"(timed from {runs(len(used))} finished on the machine that ran them{note})"
    )


def _run(config: RunConfig) -> str:
    return str(train(config))


def run_grid(configs: Sequence[RunConfig], jobs: int = 1, backend: str = "local", ray_address: str | None = None,
             cpus_per_run: float = 1.0, gpus_per_run: float = 0.0) -> list[str]:  # fmt: skip
    """Run every unfinished run (finished ones, with a ``done`` file, are skipped); returns their folders."""
    if backend not in BACKENDS:
        raise ValueError(f"Unknown backend {backend!r}. Valid: {', '.join(BACKENDS)}.")
    pending = [c for c in configs if not is_finished(c.run_dir)]
    # Oversubscribed threads slow a grid down (tdmpc#25): cores / jobs torch threads per local worker, and as many as
    # a Ray task reserves CPUs.
    threads = max(available_cores() // jobs, 1) if backend == "local" and jobs > 1 else None
    if backend == "ray":
        threads = max(int(cpus_per_run), 1)
    if threads is not None:
        pending = [c if c.num_threads else dataclasses.replace(c, num_threads=threads) for c in pending]
    print(f"{len(configs) - len(pending)} of {len(configs)} runs already finished; running {len(pending)}", flush=True)
    if backend == "ray":
        import ray

        if not ray.is_initialized():
            ray.init(address=ray_address)
        remote = ray.remote(num_cpus=cpus_per_run, num_gpus=gpus_per_run)(_run)
        return ray.get([remote.remote(config) for config in pending])
    if jobs <= 1:
        return [_run(config) for config in pending]
    # Spawned workers: each run gets a fresh interpreter (and its own GL contexts and torch threads).
    with ProcessPoolExecutor(jobs, mp_context=multiprocessing.get_context("spawn")) as pool:
        return list(pool.map(_run, pending))
