"""Agent steps per second of the headline tasks with the default pixel settings (84 px, frame stack 3, repeat 2).

Usage: ``python benchmarks/env_speed.py [--steps 1000] [--tasks mw-pick-place,...]``. Random actions; resets are
counted in the time. Prints a Markdown table for README.
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
from sb3_boos.envs import HEADLINE_TASKS

import sb3_boos  # noqa: F401


def agent_steps_per_second(task: str, steps: int) -> float:
    """Mean agent steps per second over ``steps`` steps of random actions, resets included."""
    env = gym.make(f"BOOS/{task}-v0")
    env.action_space.seed(0)
    env.reset(seed=0)
    start = time.perf_counter()
    for _ in range(steps):
        _, _, terminated, truncated, _ = env.step(env.action_space.sample())
        if terminated or truncated:
            env.reset()
    elapsed = time.perf_counter() - start
    env.close()
    return steps / elapsed


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--steps", type=int, default=1000)
    parser.add_argument("--tasks", default=",".join(HEADLINE_TASKS))
    args = parser.parse_args()
    print("| task | agent steps/s |\n| --- | --- |")
    for task in args.tasks.split(","):
        print(f"| {task} | {agent_steps_per_second(task, args.steps):.0f} |", flush=True)


if __name__ == "__main__":
    main()
