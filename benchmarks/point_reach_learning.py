"""Success rate of BOOS and of plain TD-MPC on ``BOOS/point-reach-v0`` after the same small budget, per seed.

Usage: ``python benchmarks/point_reach_learning.py [--seeds 0,1,2] [--episodes 20]``. Uses the shipped
``BOOS/point-reach-v0`` hyperparameters (1,200 agent steps, 5 scripted-expert demos for BOOS; BC only trains the
encoder and policy prior on the same demos and acts with the prior), evaluates
deterministic plans on fixed evaluation seeds and prints a Markdown table. ``tests/test_learning.py`` asserts seed 0.
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym

from sb3_boos.hyperparams_io import algorithm_kwargs, load_hyperparams
from sb3_boos.tdmpc.tdmpc import TDMPC_BOOS
from sb3_boos.training import evaluate_success


def train_and_evaluate(with_demos: bool, seed: int = 0, episodes: int = 20, bc_only: bool = False) -> float:
    """Train on point-reach with the shipped hyperparameters (demos or none; or BC only) and return the success rate."""
    hyperparams = load_hyperparams("BOOS/point-reach-v0")
    kwargs = algorithm_kwargs(hyperparams)
    if not with_demos:
        kwargs["demos"] = None
    if bc_only:
        kwargs["policy_kwargs"] = {**kwargs["policy_kwargs"], "act_with": "prior"}
    env = gym.make("BOOS/point-reach-v0")
    model = TDMPC_BOOS(hyperparams["policy"], env, seed=seed, **kwargs)
    if bc_only:
        model.pretrain_bc()
    else:
        model.learn(hyperparams["n_timesteps"])
    return evaluate_success(model, env, episodes, seed=0)[0]  # evaluation seeds 10,000 + episode for every run


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--seeds", default="0,1,2")
    parser.add_argument("--episodes", type=int, default=20)
    args = parser.parse_args()
    print("| seed | BOOS, 5 demos | TD-MPC, no demos | BC only, 5 demos | seconds |\n| --- | --- | --- | --- | --- |")
    for seed in map(int, args.seeds.split(",")):
        start = time.perf_counter()
        boos = train_and_evaluate(True, seed, args.episodes)
        plain = train_and_evaluate(False, seed, args.episodes)
        bc = train_and_evaluate(True, seed, args.episodes, bc_only=True)
        print(f"| {seed} | {boos:.0%} | {plain:.0%} | {bc:.0%} | {time.perf_counter() - start:.0f} |", flush=True)


if __name__ == "__main__":
    main()
