"""Shared fixtures: envs are closed after each test so GL contexts do not pile up."""

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import gymnasium as gym  # noqa: E402
import pytest  # noqa: E402

import sb3_boos  # noqa: E402, F401  (registers the ids)


@pytest.fixture
def make_env():
    """``make_env(task, **kwargs)``: ``gym.make("BOOS/<task>-v0", ...)``, closed at teardown."""
    made = []

    def _make(task: str, **kwargs):
        env = gym.make(f"BOOS/{task}-v0", **kwargs)
        made.append(env)
        return env

    yield _make
    for env in made:
        env.close()
