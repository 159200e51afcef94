import numpy as np
import pytest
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


def reference_plan(model: WorldModel, z: th.Tensor, horizon: int, std_floor: float, config: PlannerConfig,
                   generator: th.Generator) -> tuple[th.Tensor, th.Tensor]:  # fmt: skip
    """TD-MPC v1's loop, batched over envs: every iteration rolls out all samples and policy trajectories."""
    batch, n_s, n_p, action_dim = z.shape[0], config.num_samples, config.num_pi_trajs, model.action_dim
    z_pi, pi_actions = z.repeat_interleave(n_p, dim=0), []
    for _ in range(horizon):
        pi_actions.append(model.pi(z_pi, config.min_std, generator))
        z_pi, _ = model.next(z_pi, pi_actions[-1])
    pi_actions = th.stack(pi_actions).view(horizon, batch, n_p, action_dim)
    mean = th.zeros(horizon, batch, action_dim)
    std = th.full_like(mean, config.max_std)
    for _ in range(config.iterations):
        noise = th.randn((horizon, batch, n_s, action_dim), generator=generator)
        actions = th.cat([(mean.unsqueeze(2) + std.unsqueeze(2) * noise).clamp(-1, 1), pi_actions], dim=2)
        z_t, value, discount = z.repeat_interleave(n_s + n_p, dim=0), 0.0, 1.0
        for t in range(horizon):
            z_t, reward = model.next(z_t, actions[t].flatten(0, 1))
            value, discount = value + discount * reward, discount * config.gamma
        value = value + discount * model.Q(z_t, model.pi(z_t, config.min_std, generator)).min(dim=0).values
        elite_value, index = value.view(batch, -1).topk(config.num_elites, dim=1)
        elites = th.gather(actions, 2, index[None, :, :, None].expand(horizon, -1, -1, action_dim))
        weights = th.softmax(config.temperature * elite_value, dim=1)[None, :, :, None]
        new_mean = (weights * elites).sum(dim=2)
        std = (weights * (elites - new_mean.unsqueeze(2)) ** 2).sum(dim=2).sqrt().clamp(std_floor, config.max_std)
        mean = config.momentum * mean + (1 - config.momentum) * new_mean
    return mean.transpose(0, 1), std[0]


def test_policy_trajectories_rolled_out_once_give_the_reference_plan():
    """Their actions are fixed for the plan, so one rollout serves all iterations: the plan is TD-MPC's."""
    model = WorldModel(spaces.Box(-1, 1, (3,), np.float32), action_dim=2, latent_dim=6, mlp_dim=16, enc_dim=8).double()
    with th.no_grad():  # non-zero reward and Q heads, so that the values (and the elites) differ
        for head in (model.reward[-1], model.q.net[-1]):
            head.weight.normal_()
            head.bias.normal_()
    config = PlannerConfig(iterations=3, num_samples=32, num_elites=8, num_pi_trajs=5)
    z = th.randn(2, 6, dtype=th.float64)
    _, mean, std = plan(model, z, th.zeros(2, 3, 2), 3, 0.05, config, th.Generator().manual_seed(3))
    expected_mean, expected_std = reference_plan(model, z, 3, 0.05, config, th.Generator().manual_seed(3))
    th.testing.assert_close(mean, expected_mean, rtol=0, atol=1e-6)  # fp32 samples meet a float64 model
    th.testing.assert_close(std, expected_std, rtol=0, atol=1e-6)  # fp32 samples meet a float64 model


def model_rewarding_its_latent() -> WorldModel:
    """Reward -|a - z[:2]|^2: each env's best action is its own latent's first two entries (no matmuls, exact maths)."""
    model = WorldModel(spaces.Box(-1, 1, (3,), np.float32), action_dim=2, latent_dim=4, mlp_dim=8, enc_dim=8)
    model.next = lambda z, a: (z, -((a - z[:, :2]) ** 2).sum(-1, keepdim=True))
    model.Q = lambda z, a: th.stack([-(a - z[:, :2]).abs().sum(-1, keepdim=True)] * 2)
    return model


@pytest.mark.parametrize("explore", [False, True])
def test_shared_noise_plans_every_env_of_a_batch_as_if_it_were_alone(explore):
    model = model_rewarding_its_latent()
    config = PlannerConfig(iterations=3, num_samples=32, num_elites=4, num_pi_trajs=4)
    z, warm = th.rand(3, 4) - 0.5, th.rand(3, 3, 2) - 0.5
    together = plan(model, z, warm, 3, 0.05, config, th.Generator().manual_seed(5), explore, shared_noise=True)
    for i in range(3):
        alone = plan(model, z[i : i + 1], warm[i : i + 1], 3, 0.05, config, th.Generator().manual_seed(5), explore)
        for batched, single in zip(together, alone):
            assert th.equal(batched[i : i + 1], single)
    independent = plan(model, z, warm, 3, 0.05, config, th.Generator().manual_seed(5), explore)[0]
    assert not th.equal(independent[1:], together[0][1:]), "without sharing, env b > 0 draws other noise"


def test_one_env_draws_the_same_noise_whether_shared_or_not():
    """Sharing changes nothing for a single env: runs evaluated one env at a time reproduce bit for bit."""
    model = WorldModel(spaces.Box(-1, 1, (3,), np.float32), action_dim=2, latent_dim=4, mlp_dim=8, enc_dim=8)
    config = PlannerConfig(iterations=2, num_samples=16, num_elites=4, num_pi_trajs=3)
    z, warm = th.randn(1, 4), th.zeros(1, 3, 2)
    shared = plan(model, z, warm, 3, 0.05, config, th.Generator().manual_seed(2), shared_noise=True)
    own = plan(model, z, warm, 3, 0.05, config, th.Generator().manual_seed(2))
    assert all(th.equal(a, b) for a, b in zip(shared, own))
