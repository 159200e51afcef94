"""Time one TD-MPC update and one planned action at the reference configuration (DESIGN.md section 7).

Usage: ``python benchmarks/tdmpc_speed.py [--precision fp32|bf16|auto] [--device cpu|cuda] [--repeats 5]
[--threads N] [--clock wall|cpu] [--compile MODE] [--tiny]``. Configurations:

- update, state observations (39), batch 512, horizon 5;
- update, pixels 9 x 84 x 84, batch 256, horizon 5 (sampling from a filled BOOSReplayBuffer and augmentation
  included, as in ``TDMPC_BOOS.train``);
- one planned action: 6 iterations x (512 samples + 25 policy trajectories) x horizon 5, pixel encoder included.

Networks and MPPI settings are TD-MPC's defaults. Prints the median of ``--repeats`` calls after one warm-up call
(the plan: of ``4 x --repeats`` calls). ``--clock cpu`` times the process's CPU time instead of the wall clock:
with ``--threads 1`` on a shared machine it is the figure that other processes disturb least. ``--tiny`` shrinks
batches, images and networks to check that the script runs (a smoke test, not a measurement).
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable

import gymnasium as gym
import numpy as np
import torch as th
from gymnasium import spaces

from sb3_boos import TDMPC_BOOS
from sb3_boos.allocator import tune_allocator
from sb3_boos.tdmpc.precision import PRECISIONS

# The sizes of the three rows, and of their --tiny smoke versions.
FULL = dict(state_batch=512, pixel_batch=256, image=84, transitions=5000, policy_kwargs={})
TINY_NETWORKS = dict(mlp_dim=32, enc_dim=16, num_samples=32, num_elites=8, cnn_layers=((8, 3, 2), (8, 3, 2)))
TINY = dict(state_batch=16, pixel_batch=8, image=32, transitions=300, policy_kwargs=TINY_NETWORKS)
REFERENCE_MS = (224, 2120, 145)  # reference TD-MPC v1 on this kind of CPU, DESIGN.md section 7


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


def filled_model(observation_space: spaces.Space, batch_size: int, device: str, frame_stack: int, precision: str,
                 transitions: int, policy_kwargs: dict) -> TDMPC_BOOS:  # fmt: skip
    """A TDMPC_BOOS on an env of random observations, its buffer filled with ``transitions`` random transitions."""
    env = _SpaceEnv(observation_space, 4)
    model = TDMPC_BOOS("MlpPolicy", env, batch_size=batch_size, buffer_size=20_000, frame_stack=frame_stack,
                       device=device, seed=0, precision=precision, policy_kwargs=policy_kwargs)  # fmt: skip
    buffer = model.replay_buffer
    rng = np.random.default_rng(0)
    obs = observation_space.sample()[None]
    for i in range(transitions):
        next_obs = observation_space.sample()[None]
        if frame_stack > 1:
            next_obs = np.concatenate([obs[:, 3:], next_obs[:, :3]], axis=1)
        done = i % 100 == 99
        buffer.add(obs, next_obs, rng.uniform(-1, 1, (1, 4)), rng.random(1), np.array([done]), [{"TimeLimit.truncated": done}])
        obs = observation_space.sample()[None] if done else next_obs
    model._setup_learn(0)
    model.policy.planning_horizon = 5
    return model


def median_seconds(
    fn: Callable[[], object], repeats: int, device: str, clock: Callable[[], float] = time.perf_counter
) -> float:
    """Median time of ``repeats`` calls of ``fn`` after one warm-up call (device work included) on ``clock``."""
    fn()
    times = []
    for _ in range(repeats):
        if device.startswith("cuda"):
            th.cuda.synchronize()
        start = clock()
        fn()
        if device.startswith("cuda"):
            th.cuda.synchronize()
        times.append(clock() - start)
    return statistics.median(times)


def measure(device: str, precision: str, repeats: int, tiny: bool = False, clock: Callable[[], float] = time.perf_counter,
            compile_mode: str | None = None) -> list[tuple[str, int, float]]:  # fmt: skip
    """The three rows: ``(what, reference ms, seconds)``; a compiled run's compile time lies in the warm-up call."""
    sizes = TINY if tiny else FULL
    policy_kwargs = dict(sizes["policy_kwargs"], compile_mode=compile_mode)
    image, kwargs = sizes["image"], dict(transitions=sizes["transitions"], policy_kwargs=policy_kwargs)
    state = filled_model(spaces.Box(-10, 10, (39,), np.float32), sizes["state_batch"], device, 1, precision, **kwargs)
    pixels = filled_model(
        spaces.Box(0, 255, (9, image, image), np.uint8), sizes["pixel_batch"], device, 3, precision, **kwargs
    )
    obs = pixels.observation_space.sample()[None]
    planner = pixels.policy.planner
    state_batch, pixel_batch = sizes["state_batch"], sizes["pixel_batch"]
    return [
        (f"update, state obs (39), batch {state_batch}, H 5", REFERENCE_MS[0],
         median_seconds(lambda: state.train(1, state_batch), repeats, device, clock)),
        (f"update, pixels 9x{image}x{image}, batch {pixel_batch}, H 5", REFERENCE_MS[1],
         median_seconds(lambda: pixels.train(1, pixel_batch), repeats, device, clock)),
        (f"plan one action ({planner.iterations} it x {planner.num_samples + planner.num_pi_trajs} samples x H 5)",
         REFERENCE_MS[2], median_seconds(lambda: pixels.predict(obs, deterministic=False), repeats * 4, device, clock)),
    ]  # fmt: skip


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--device", default="cuda" if th.cuda.is_available() else "cpu")
    parser.add_argument("--precision", default="fp32", choices=PRECISIONS)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--threads", type=int, default=None, help="torch threads (default: torch's own choice)")
    parser.add_argument("--clock", default="wall", choices=("wall", "cpu"), help="wall clock or process CPU time")
    parser.add_argument("--compile", default=None, help="compile_mode of the policy: default, reduce-overhead, ...")
    parser.add_argument("--tiny", action="store_true", help="tiny sizes: checks that the script runs, measures nothing")
    args = parser.parse_args()
    if args.threads is not None:
        th.set_num_threads(args.threads)
    clock = time.perf_counter if args.clock == "wall" else time.process_time
    start = time.perf_counter()
    rows = measure(args.device, args.precision, args.repeats, args.tiny, clock, args.compile)
    elapsed = time.perf_counter() - start
    name = th.cuda.get_device_name(args.device) if args.device.startswith("cuda") else "CPU"
    setting = f"precision {args.precision}, compile {args.compile}, {args.clock} clock, threads {th.get_num_threads()}"
    setting += f", allocator {'tuned' if tune_allocator() else 'glibc defaults'} (sb3_boos/allocator.py)"
    print(f"device: {args.device} ({name}), torch {th.__version__}, {setting}")
    print("| what | reference TD-MPC (CPU, DESIGN.md) | sb3-boos | speed-up |\n| --- | --- | --- | --- |")
    for what, reference_ms, seconds in rows:
        print(f"| {what} | {reference_ms:,} ms | {1000 * seconds:,.0f} ms | {reference_ms / (1000 * seconds):.2f}x |")
    print(f"(whole script {elapsed:.0f} s, model set-up and any compiling included)")


if __name__ == "__main__":
    main()
