"""The Figure 1 grid (tasks x methods x seeds) as independent runs: a local process pool, or Ray tasks."""

from __future__ import annotations

import multiprocessing
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

from sb3_boos.training import RunConfig, make_config, train

BACKENDS = ("local", "ray")


def grid(tasks: Sequence[str], methods: Sequence[str], seeds: int, out: str | Path, **config_kwargs: Any) -> list[RunConfig]:
    """The checked configuration of every run of the grid (all errors raised before any run starts)."""
    return [
        make_config(env_id, method, log_folder=str(out), progress_bar=False, verbose=0, seed=seed, **config_kwargs)
        for env_id in tasks
        for method in methods
        for seed in range(seeds)
    ]


def _run(config: RunConfig) -> str:
    return str(train(config))


def run_grid(configs: Sequence[RunConfig], jobs: int = 1, backend: str = "local", ray_address: str | None = None,
             cpus_per_run: float = 1.0, gpus_per_run: float = 0.0) -> list[str]:  # fmt: skip
    """Run every unfinished run (finished ones, with a ``done`` file, are skipped); returns their folders."""
    if backend not in BACKENDS:
        raise ValueError(f"Unknown backend {backend!r}. Valid: {', '.join(BACKENDS)}.")
    pending = [c for c in configs if not (c.run_dir / "done").is_file()]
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
