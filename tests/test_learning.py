"""Proof that TDMPC_BOOS learns: sparse-reward pixels, 5 demos, a CPU budget of seconds."""

import gymnasium as gym
import numpy as np
import pytest

from sb3_boos import TDMPC_BOOS, record_demos

POLICY = dict(latent_dim=32, mlp_dim=128, enc_dim=64, cnn_layers=((16, 3, 2), (16, 3, 2)), num_samples=128,
              num_elites=16, iterations=4)  # fmt: skip
BUDGET = 1200  # agent steps: 48 episodes


def train_and_evaluate(with_demos: bool) -> float:
    env = gym.make("BOOS/point-reach-v0")  # 24 px, the point must reach the centre; reward 1 only inside
    demos = record_demos(lambda obs: env.unwrapped.expert_action(), env, n=5, seed=0) if with_demos else None
    model = TDMPC_BOOS(
        "CnnPolicy", env, demos=demos, learning_starts=250, batch_size=64, horizon=3, learning_rate=1e-3,
        std_schedule=(0.5, 0.05, 1500), horizon_schedule=(1, 3, 1000), buffer_size=20_000, augmentation_pad=1,
        policy_kwargs=POLICY, seed=0,
    )  # fmt: skip
    model.learn(BUDGET)
    successes = []
    for episode in range(20):
        obs, _ = env.reset(seed=10_000 + episode)
        start, done = True, False
        while not done:
            action, _ = model.predict(obs, episode_start=np.array([start]), deterministic=True)
            obs, _, terminated, truncated, info = env.step(action)
            start, done = False, terminated or truncated
        successes.append(info["is_success"])
    return float(np.mean(successes))


@pytest.fixture(scope="module")
def success_rates():
    return {"boos": train_and_evaluate(with_demos=True), "tdmpc": train_and_evaluate(with_demos=False)}


def test_boos_with_five_demos_solves_the_pixel_task(success_rates):
    assert success_rates["boos"] >= 0.8, success_rates


def test_the_same_budget_without_demos_does_clearly_worse(success_rates):
    assert success_rates["tdmpc"] <= success_rates["boos"] - 0.4, success_rates
