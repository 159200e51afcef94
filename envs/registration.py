"""Gymnasium registration of the ``BOOS/...-v0`` ids."""

from __future__ import annotations

import inspect
from typing import Any

import gymnasium as gym
from sb3_boos.envs.manipulation_env import ManipulationEnv
from sb3_boos.envs.tasks import TASKS

_ENV_KEYWORDS = tuple(name for name in inspect.signature(ManipulationEnv).parameters if name != "task")


def make_manipulation_env(task: str, **kwargs: Any) -> ManipulationEnv:
    """Entry point of the registered ids: a bad keyword gets an error that lists the valid ones."""
    unknown = sorted(set(kwargs) - set(_ENV_KEYWORDS))
    if unknown:
        raise TypeError(f"Unknown keyword(s) {unknown} for {task!r}. Valid keywords: {', '.join(_ENV_KEYWORDS)}.")
    return ManipulationEnv(task, **kwargs)


make_manipulation_env.metadata = ManipulationEnv.metadata  # gym.make reads the render modes from the entry point


def register_envs() -> None:
    """Register every task once; safe to call again."""
    if "BOOS/point-reach-v0" not in gym.registry:
        gym.register(id="BOOS/point-reach-v0", entry_point="sb3_boos.envs.point_reach:PointReachEnv", max_episode_steps=25)
    for spec in TASKS.values():
        if spec.env_id in gym.registry:
            continue
        gym.register(
            id=spec.env_id,
            entry_point="sb3_boos.envs.registration:make_manipulation_env",
            max_episode_steps=spec.episode_length,
            kwargs={"task": spec.name},
        )
