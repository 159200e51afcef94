import numpy as np
import torch as th
from gymnasium import spaces

from sb3_boos.tdmpc.planner import PlannerConfig, plan
from sb3_boos.tdmpc.world_model import WorldModel

TARGET = th.tensor([0.5, -0.3])


def model_that_rewards(target: th.Tensor) -> WorldModel:
    """A world model whose predicted reward is -|a - target|^2, and whose Q is zero."""
    model = WorldModel(spaces.Box(-1, 1, (3,), np.float32), action_dim=2, latent_dim=4, mlp_dim=8, enc_dim=8)
    model.next = lambda z, a: (z, -((a - target) ** 2).sum(-1, keepdim=True))
    model.Q = lambda z, a: th.zeros(2, z.shape[0], 1)
    return model


def test_mppi_finds_the_rewarded_action_for_every_env():
    model = model_that_rewards(TARGET)
    config = PlannerConfig(iterations=6, num_samples=256, num_elites=32, num_pi_trajs=8)
    z = th.zeros(3, 4)
    action, mean, std = plan(model, z, th.zeros(3, 4, 2), 4, 0.05, config, th.Generator().manual_seed(0))
    assert action.shape == (3, 2) and mean.shape == (3, 4, 2) and std.shape == (3, 2)
    assert (action - TARGET).abs().max() < 0.15
    assert (mean - TARGET).abs().max() < 0.15
    assert action.abs().max() <= 1


def test_seeded_plans_repeat_and_exploration_adds_noise():
    model = model_that_rewards(TARGET)
    config = PlannerConfig(iterations=2, num_samples=64, num_elites=8, num_pi_trajs=4)
    z, warm = th.zeros(2, 4), th.zeros(2, 3, 2)
    first = plan(model, z, warm, 3, 0.05, config, th.Generator().manual_seed(7))[0]
    again = plan(model, z, warm, 3, 0.05, config, th.Generator().manual_seed(7))[0]
    explored = plan(model, z, warm, 3, 0.05, config, th.Generator().manual_seed(7), explore=True)[0]
    assert th.equal(first, again) and not th.equal(first, explored)


def test_the_std_floor_holds():
    model = model_that_rewards(TARGET)
    config = PlannerConfig(iterations=6, num_samples=128, num_elites=16, num_pi_trajs=0)
    _, _, std = plan(model, th.zeros(1, 4), th.zeros(1, 2, 2), 2, 0.3, config, th.Generator().manual_seed(0))
    assert (std >= 0.3 - 1e-6).all()
