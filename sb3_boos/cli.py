"""``python -m sb3_boos <command>``: the library's command line."""

from __future__ import annotations

import argparse
from collections.abc import Sequence

import gymnasium as gym
import numpy as np

from sb3_boos.contact_sheet import tile_rows, write_png
from sb3_boos.envs import TASKS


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


def main(argv: Sequence[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m sb3_boos", description=__doc__)
    commands = parser.add_subparsers(dest="command", required=True)
    sheet = commands.add_parser("render-tasks", help="render a few frames of every task into one PNG")
    sheet.add_argument("--out", default="tasks.png", help="PNG file to write")
    sheet.add_argument("--tasks", default="all", help="comma-separated task names (e.g. mw-pick-place), or 'all'")
    sheet.add_argument("--frames", type=int, default=3, help="frames per task")
    sheet.add_argument("--image-size", type=int, default=84)
    sheet.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)

    if args.command == "render-tasks":
        tasks = list(TASKS) if args.tasks == "all" else args.tasks.split(",")
        unknown = [t for t in tasks if t not in TASKS]
        if unknown:
            parser.error(f"unknown task(s) {unknown}; valid: {', '.join(TASKS)}")
        render_tasks(args.out, tasks, args.frames, args.image_size, args.seed)
