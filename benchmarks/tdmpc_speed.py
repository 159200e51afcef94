"""Time one TD-MPC update and one planned action at the reference configuration (DESIGN.md section 7).

Usage: ``python benchmarks/tdmpc_speed.py [--device cpu|cuda] [--repeats 5]``. Configurations:

- update, state observations (39), batch 512, horizon 5;
- update, pixels 9 x 84 x 84, batch 256, horizon 5 (sampling from a filled BOOSReplayBuffer and augmentation
  included, as in ``TDMPC_BOOS.train``);
- one planned action: 6 iterations x (512 samples + 25 policy trajectories) x horizon 5, pixel encoder included.

Networks and MPPI settings are TD-MPC's defaults. Prints the median of ``--repeats`` calls after one warm-up call.
"""

from __future__ import annotations

import argparse
import statistics
import time

import gymnasium as gym
import numpy as np
import torch as th
from gymnasium import spaces

from sb3_boos import TDMPC_BOOS


class _SpaceEnv(gym.Env):
    """An env that only carries spaces, to build models without a simulator."""

    def __init__(self, observation_space: spaces.Space, action_dim: int) -> None:
        self.observation_space = observation_space
        self.action_space = spaces.Box(-1, 1, (action_dim,), np.float32)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return self.observation_space.sample(), {}

    def step(self, action):
        return self.observation_space.sample(), 0.0, False, False, {}


def _filled_model(observation_space: spaces.Space, batch_size: int, device: str, frame_stack: int) -> TDMPC_BOOS:
    model = TDMPC_BOOS("MlpPolicy", _SpaceEnv(observation_space, 4), batch_size=batch_size, buffer_size=20_000,
                       frame_stack=frame_stack, device=device, seed=0)  # fmt: skip
    buffer = model.replay_buffer
    rng = np.random.default_rng(0)
    obs = observation_space.sample()[None]
    for i in range(5000):
        next_obs = observation_space.sample()[None]
        if frame_stack > 1:
            next_obs = np.concatenate([obs[:, 3:], next_obs[:, :3]], axis=1)
        done = i % 100 == 99
        buffer.add(obs, next_obs, rng.uniform(-1, 1, (1, 4)), rng.random(1), np.array([done]), [{"TimeLimit.truncated": done}])
        obs = observation_space.sample()[None] if done else next_obs
    model._setup_learn(0)
    model.policy.planning_horizon = 5
    return model


def _median_seconds(fn, repeats: int, device: str) -> float:
    fn()
    times = []
    for _ in range(repeats):
        if device == "cuda":
            th.cuda.synchronize()
        start = time.perf_counter()
        fn()
        if device == "cuda":
            th.cuda.synchronize()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--device", default="cuda" if th.cuda.is_available() else "cpu")
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    device = args.device
    state = _filled_model(spaces.Box(-10, 10, (39,), np.float32), 512, device, 1)
    pixels = _filled_model(spaces.Box(0, 255, (9, 84, 84), np.uint8), 256, device, 3)
    obs = pixels.observation_space.sample()[None]
    rows = [
        ("update, state obs (39), batch 512, H 5", 224, _median_seconds(lambda: state.train(1, 512), args.repeats, device)),
        ("update, pixels 9x84x84, batch 256, H 5", 2120, _median_seconds(lambda: pixels.train(1, 256), args.repeats, device)),
        ("plan one action (6 it x 537 samples x H 5)", 145,
         _median_seconds(lambda: pixels.predict(obs, deterministic=False), args.repeats * 4, device)),
    ]  # fmt: skip
    print(f"device: {device}, torch {th.__version__}, threads {th.get_num_threads()}")
    print("| what | reference TD-MPC (CPU, DESIGN.md) | sb3-boos | speed-up |\n| --- | --- | --- | --- |")
    for what, reference_ms, seconds in rows:
        print(f"| {what} | {reference_ms:,} ms | {1000 * seconds:,.0f} ms | {reference_ms / (1000 * seconds):.2f}x |")


if __name__ == "__main__":
    main()
