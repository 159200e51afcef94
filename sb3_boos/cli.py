"""``python -m sb3_boos <command>``: train, enjoy, figure1, plot, render-tasks."""

from __future__ import annotations

import argparse
import ast
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from sb3_boos.contact_sheet import tile_rows, write_png
from sb3_boos.envs import HEADLINE_TASKS, TASKS


def render_tasks(out: str, tasks: Sequence[str], n_frames: int, image_size: int, seed: int) -> None:
    """Write one PNG with ``n_frames`` frames (every 10 random steps) of each task's default camera."""
    rows = []
    for task in tasks:
        env = gym.make(f"BOOS/{task}-v0", image_size=image_size, frame_stack=1)
        env.action_space.seed(seed)
        obs, _ = env.reset(seed=seed)
        frames = [obs]
        while len(frames) < n_frames:
            for _ in range(10):
                obs, *_ = env.step(env.action_space.sample())
            frames.append(obs)
        env.close()
        rows.append(np.concatenate([frame.transpose(1, 2, 0) for frame in frames], axis=1))
        print(f"rendered {task}", flush=True)
    path = write_png(out, tile_rows(rows, list(tasks), columns=6 if len(tasks) > 12 else 2))
    print(f"wrote {path} ({len(tasks)} tasks)")


def _add_run_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("-conf", "--conf", default=None, help="hyperparameter YAML (rl-zoo format); default the shipped one")
    parser.add_argument("--n-timesteps", type=int, default=None, help="agent steps (overrides the YAML)")
    parser.add_argument("--device", default="auto")
    # No argparse defaults here: RunConfig's or the smoke preset's apply unless a flag is given.
    parser.add_argument(
        "--eval-freq",
        type=int,
        default=None,
        help="evaluate every N agent steps (default: every 2,000 env steps, MoDem's cadence)",
    )
    parser.add_argument("--eval-episodes", type=int, default=None, help="episodes per evaluation, sticky success (30)")
    parser.add_argument(
        "--eval-batch", type=int, default=None, help="evaluation episodes planned at once (default: all on a GPU, 1 on a CPU)"
    )
    parser.add_argument("--checkpoint-freq", type=int, default=None, help="checkpoint every N agent steps (10,000)")
    parser.add_argument("--keep-checkpoints", action="store_true", help="keep the checkpoints of a finished run")
    parser.add_argument("--cpu-smoke", action="store_true", help="tiny networks and budget: the pipeline in minutes")
    parser.add_argument(
        "-params",
        "--hyperparams",
        nargs="+",
        default=None,
        metavar="KEY:VALUE",
        help="override hyperparameters of the YAML, as rl-zoo's -params (e.g. learning_rate:1e-3)",
    )
    parser.add_argument(
        "--env-kwargs",
        nargs="+",
        default=None,
        metavar="KEY:VALUE",
        help="env keywords on top of the YAML's env_kwargs (e.g. obs_mode:state image_size:64)",
    )
    parser.add_argument("--n-envs", type=int, default=None, help="training envs stepped together (1)")
    parser.add_argument(
        "--precision", default=None, choices=("fp32", "bf16", "auto"), help="compute precision (auto: bf16 where native)"
    )
    parser.add_argument("--track", action="store_true", help="log to Weights & Biases too (pip install 'sb3-boos[track]')")
    parser.add_argument("--wandb-project", default=None, help="W&B project of tracked runs (sb3-boos)")
    parser.add_argument("--eval-video", type=int, default=None, metavar="N", help="a TensorBoard video every N evaluations")


def parse_key_values(items: Sequence[str] | None, flag: str) -> dict[str, Any]:
    """``["key:value", ...]`` as rl-zoo's ``-params`` reads them: each value a Python literal (``1e-3``, ``True``,
    ``[1, 2]``, ``'text'``) or else the text itself (``MlpPolicy``, ``"dict(latent_dim=8)"``)."""
    parsed: dict[str, Any] = {}
    for item in items or []:
        key, separator, text = item.partition(":")
        if not separator or not key.strip():
            raise ValueError(f"{flag} takes KEY:VALUE pairs, got {item!r}.")
        try:
            value = ast.literal_eval(text)
        except (ValueError, SyntaxError):
            value = text
        parsed[key.strip()] = value
    return parsed


def _run_kwargs(args: argparse.Namespace) -> dict:
    kwargs = dict(conf=args.conf, cpu_smoke=args.cpu_smoke, device=args.device)
    overrides = parse_key_values(args.hyperparams, "-params")
    if args.n_timesteps is not None:
        overrides["n_timesteps"] = args.n_timesteps
    if args.precision is not None:
        overrides["precision"] = args.precision
    if overrides:
        kwargs["overrides"] = overrides
    env_kwargs = parse_key_values(args.env_kwargs, "--env-kwargs")
    if env_kwargs:
        kwargs["env_kwargs"] = env_kwargs
    if args.n_envs is not None:
        kwargs["n_envs"] = args.n_envs
    for flag, name in (("eval_freq", "eval_freq"), ("eval_episodes", "n_eval_episodes"), ("eval_batch", "eval_batch"),
                       ("checkpoint_freq", "checkpoint_freq")):  # fmt: skip
        if getattr(args, flag) is not None:  # explicit flags win over the smoke preset
            kwargs[name] = getattr(args, flag)
    if args.keep_checkpoints:
        kwargs["keep_checkpoints"] = True
    if args.track:
        kwargs["track"] = True
    for flag in ("wandb_project", "eval_video"):
        if getattr(args, flag) is not None:
            kwargs[flag] = getattr(args, flag)
    return kwargs


def main(argv: Sequence[str] | None = None) -> None:
    from sb3_boos.training import METHODS

    parser = argparse.ArgumentParser(prog="python -m sb3_boos", description=__doc__)
    commands = parser.add_subparsers(dest="command", required=True)

    train = commands.add_parser("train", help="train one run (BOOS by default), with evaluations and checkpoints")
    train.add_argument("--env", default="BOOS/mw-pick-place-v0")
    train.add_argument("--method", default="boos", help=f"one of {', '.join(METHODS)}")
    train.add_argument("--seed", type=int, default=0)
    train.add_argument("--log-folder", default="logs")
    train.add_argument("--resume", default=None, metavar="RUN_DIR", help="continue the run in RUN_DIR from its checkpoint")
    train.add_argument("--num-threads", type=int, default=None, help="torch threads (default: torch's)")
    _add_run_arguments(train)

    enjoy = commands.add_parser("enjoy", help="play a trained model (and record a video)")
    enjoy.add_argument("--env", required=True)
    enjoy.add_argument("--model", required=True, help="a saved model (.zip)")
    enjoy.add_argument("--episodes", type=int, default=3)
    enjoy.add_argument("--video", default=None, help="MP4 file to write")
    enjoy.add_argument("--seed", type=int, default=0)

    fig = commands.add_parser("figure1", help="run the paper's grid: tasks x methods x seeds")
    fig.add_argument("--tasks", default=",".join(f"BOOS/{t}-v0" for t in HEADLINE_TASKS))
    fig.add_argument("--methods", default="bc,tdmpc-ft,boos")
    fig.add_argument("--seeds", type=int, default=4)
    fig.add_argument("--preset", default="paper", help="shipped hyperparameters: paper, v1 or cpu (-conf replaces it)")
    fig.add_argument("--out", default=None, help="results folder (default results/<preset>)")
    fig.add_argument("--jobs", type=int, default=1, help="runs in parallel (local backend); each gets cores / N threads")
    fig.add_argument("--num-threads", type=int, default=None, help="torch threads per run (default: cores / jobs)")
    fig.add_argument("--dry-run", action="store_true", help="print the runs, the disk and the time they need, run nothing")
    fig.add_argument("--backend", default="local", help="local or ray")
    fig.add_argument("--ray-address", default=None)
    fig.add_argument("--cpus-per-run", type=float, default=1.0)
    fig.add_argument("--gpus-per-run", type=float, default=0.0)
    _add_run_arguments(fig)

    plot = commands.add_parser("plot", help="draw Figure 1 from a results folder (rliable intervals)")
    plot.add_argument("results")
    plot.add_argument("--out", default=None, help="file stem (default RESULTS/figure1)")
    plot.add_argument("--reps", type=int, default=2000, help="bootstrap repetitions")

    sheet = commands.add_parser("render-tasks", help="render a few frames of every task into one PNG")
    sheet.add_argument("--out", default="tasks.png", help="PNG file to write")
    sheet.add_argument("--tasks", default="all", help="comma-separated task names (e.g. mw-pick-place), or 'all'")
    sheet.add_argument("--frames", type=int, default=3, help="frames per task")
    sheet.add_argument("--image-size", type=int, default=84)
    sheet.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)

    from sb3_boos.checkpoints import CheckpointError, DiskSpaceError
    from sb3_boos.run_folder import RunLockedError

    try:
        _dispatch(args, parser)
    except (ValueError, TypeError, FileNotFoundError, CheckpointError, DiskSpaceError, RunLockedError) as error:
        parser.exit(2, f"error: {error}\n")  # bad input or an unusable run folder: one clear line, no traceback


def _dispatch(args: argparse.Namespace, parser: argparse.ArgumentParser) -> None:
    if args.command == "train":
        from sb3_boos.training import make_config, resume, train

        if args.resume:
            given = [
                flag
                for flag in (
                    "conf",
                    "n_timesteps",
                    "eval_freq",
                    "eval_episodes",
                    "eval_batch",
                    "hyperparams",
                    "env_kwargs",
                    "n_envs",
                )
                if getattr(args, flag) is not None
            ]
            given += ["cpu_smoke"] * args.cpu_smoke  # fmt: skip
            if given:
                raise ValueError(f"--resume continues the run as configured in its config.json; drop {given}.")
            overrides = {"device": args.device}
            if args.num_threads is not None:
                overrides["num_threads"] = args.num_threads
            if args.checkpoint_freq is not None:
                overrides["checkpoint_freq"] = args.checkpoint_freq
            print(f"run finished: {resume(args.resume, **overrides)}")
            return
        config = make_config(args.env, args.method, seed=args.seed, log_folder=args.log_folder, announce=True,
                             num_threads=args.num_threads, **_run_kwargs(args))  # fmt: skip
        print(f"run finished: {train(config)}")
    elif args.command == "enjoy":
        from sb3_boos.enjoy import enjoy

        enjoy(args.env, args.model, args.episodes, args.video, args.seed)
    elif args.command == "figure1":
        from sb3_boos.figure1 import describe_grid_disk, describe_grid_time, grid, run_grid
        from sb3_boos.hyperparams_io import preset_path
        from sb3_boos.run_folder import is_finished

        threads = 1 if args.num_threads is None else args.num_threads
        for flag, value in (("--seeds", args.seeds), ("--jobs", args.jobs), ("--num-threads", threads)):
            if value < 1:
                parser.error(f"{flag} must be at least 1, got {value}.")
        try:
            shipped = preset_path(args.preset)
        except ValueError as error:
            parser.error(str(error))
        args.conf = args.conf or str(shipped)
        args.out = args.out or str(Path("results") / args.preset)
        configs = grid(args.tasks.split(","), args.methods.split(","), args.seeds, args.out, num_threads=args.num_threads,
                       **_run_kwargs(args))  # fmt: skip
        print(describe_grid_disk(configs, args.jobs))
        # A checkout's committed results of the preset time the runs of a fresh results folder too.
        committed = Path(__file__).resolve().parents[1] / "results" / args.preset
        print(describe_grid_time(configs, args.jobs, reference=[committed] if committed.is_dir() else []), flush=True)
        if args.dry_run:
            for config in configs:
                state = "finished" if is_finished(config.run_dir) else "to run"
                print(f"  {config.env_id} {config.method} seed {config.seed}: {state} ({config.run_dir})")
            return
        run_grid(configs, args.jobs, args.backend, args.ray_address, args.cpus_per_run, args.gpus_per_run)
        print(f"grid finished; draw it with: python -m sb3_boos plot {args.out}")
    elif args.command == "plot":
        from sb3_boos.plotting import plot_results

        for path in plot_results(args.results, args.out, args.reps):
            print(f"wrote {path}")
    elif args.command == "render-tasks":
        tasks = list(TASKS) if args.tasks == "all" else args.tasks.split(",")
        unknown = [t for t in tasks if t not in TASKS]
        if unknown:
            parser.error(f"unknown task(s) {unknown}; valid: {', '.join(TASKS)}")
        render_tasks(args.out, tasks, args.frames, args.image_size, args.seed)
