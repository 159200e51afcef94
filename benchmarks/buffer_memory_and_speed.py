"""BOOSReplayBuffer: bytes per stored transition and sampling time at the paper's pixel setting.

Usage: ``python benchmarks/buffer_memory_and_speed.py [--transitions 100000]``. Fills the buffer with synthetic
84 px frames (episodes of 100 steps, frame stack 3), then times one ``add`` followed by ``sample_sequences(256, 5)``
or ``sample(256)`` (median of 20 calls, CPU tensors), and compares the memory with SB3's own ``ReplayBuffer``.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
from gymnasium import spaces

from sb3_boos.buffers import BOOSReplayBuffer


def median_ms(fn, repeats: int = 20) -> float:
    """Median wall time of ``fn()`` in milliseconds."""
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return 1000 * statistics.median(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--transitions", type=int, default=100_000)
    args = parser.parse_args()
    n = args.transitions
    obs_space = spaces.Box(0, 255, (9, 84, 84), np.uint8)
    buffer = BOOSReplayBuffer(n, obs_space, spaces.Box(-1, 1, (4,), np.float32), device="cpu", frame_stack=3)
    rng = np.random.default_rng(0)
    frames = rng.integers(0, 256, (64, 3, 84, 84), dtype=np.uint8)
    obs = np.concatenate([frames[0]] * 3)[None]
    start = time.perf_counter()
    for i in range(n):
        next_obs = np.concatenate([obs[0, 3:], frames[i % 64]])[None]
        done = i % 100 == 99
        buffer.add(obs, next_obs, np.zeros((1, 4)), np.zeros(1), np.array([done]), [{"TimeLimit.truncated": done}])
        obs = np.concatenate([frames[(i + 1) % 64]] * 3)[None] if done else next_obs
    add_us = 1e6 * (time.perf_counter() - start) / n
    frame = 3 * 84 * 84
    per_transition = buffer.nbytes / n
    print(f"transitions: {n}, stored bytes: {buffer.nbytes / 2**20:.0f} MiB")
    print(f"bytes per transition: {per_transition:.0f} = {per_transition / frame:.3f} x one 3x84x84 frame")
    print(f"SB3 ReplayBuffer: {2 * 9 * 84 * 84} bytes per transition (obs + next_obs, 3 frames each) = 6 frames")
    print(f"add: {add_us:.0f} us per transition")

    def step_then(sample):  # as in training: one new transition before every batch, so nothing stays cached
        def run():
            buffer.add(obs, next_obs, np.zeros((1, 4)), np.zeros(1), np.array([False]), [{}])
            sample()

        return run

    print(f"add + sample_sequences(256, horizon=5): {median_ms(step_then(lambda: buffer.sample_sequences(256, 5))):.1f} ms")
    print(f"add + sample(256): {median_ms(step_then(lambda: buffer.sample(256))):.1f} ms")


if __name__ == "__main__":
    main()
