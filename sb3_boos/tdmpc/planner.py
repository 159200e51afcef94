"""MPPI planning in TD-MPC's latent space, batched over envs and samples (loops only over iterations and time).

``plan`` is a plain function of a :class:`~sb3_boos.tdmpc.world_model.WorldModel`; shapes use ``B`` envs,
``N`` sampled plus policy trajectories, horizon ``H`` and action size ``A``.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch as th

from sb3_boos.tdmpc.world_model import WorldModel


@dataclass
class PlannerConfig:
    """MPPI settings (TD-MPC's defaults)."""

    iterations: int = 6
    num_samples: int = 512
    num_elites: int = 64
    num_pi_trajs: int = 25  # mixture coefficient 0.05 of 512
    temperature: float = 0.5
    momentum: float = 0.1
    max_std: float = 2.0
    min_std: float = 0.05  # noise of the policy prior's trajectories
    gamma: float = 0.99


def rollout_value(model: WorldModel, z: th.Tensor, actions: th.Tensor, gamma: float, min_std: float,
                  generator: th.Generator | None) -> th.Tensor:  # fmt: skip
    """Discounted predicted return of action sequences plus the terminal min-Q: z ``(M, L)``, actions ``(H, M, A)``
    -> ``(M, 1)``."""
    value, discount = th.zeros(z.shape[0], 1, device=z.device), 1.0
    for a in actions:
        z, reward = model.next(z, a)
        value = value + discount * reward
        discount *= gamma
    terminal = model.Q(z, model.pi(z, min_std, generator)).min(dim=0).values
    return value + discount * terminal


def policy_trajectories(model: WorldModel, z: th.Tensor, horizon: int, n: int, min_std: float,
                        generator: th.Generator | None) -> th.Tensor:  # fmt: skip
    """``n`` noisy rollouts of the policy prior per env: z ``(B, L)`` -> actions ``(H, B, n, A)``."""
    batch = z.shape[0]
    z = z.repeat_interleave(n, dim=0)
    actions = []
    for _ in range(horizon):
        a = model.pi(z, min_std, generator)
        actions.append(a)
        z, _ = model.next(z, a)
    return th.stack(actions).view(horizon, batch, n, -1)


@th.no_grad()
def plan(
    model: WorldModel,
    z: th.Tensor,
    warm_mean: th.Tensor,
    horizon: int,
    std_floor: float,
    config: PlannerConfig,
    generator: th.Generator | None = None,
    explore: bool = False,
) -> tuple[th.Tensor, th.Tensor, th.Tensor]:
    """One MPPI plan per env.

    :param model: the world model
    :param z: latents of the current observations ``(B, L)``
    :param warm_mean: initial mean of the action sequence ``(B, H, A)`` (zeros, or the last plan shifted by one)
    :param horizon: planning horizon H
    :param std_floor: lower clamp of the sampling std (TD-MPC's std schedule)
    :param config: MPPI settings
    :param generator: random source (seeded per call for reproducible deterministic plans)
    :param explore: add the first step's std times Gaussian noise to the executed action
    :return: executed actions ``(B, A)`` in [-1, 1], the final mean ``(B, H, A)`` and the first step's std ``(B, A)``
    """
    batch, action_dim, device = z.shape[0], model.action_dim, z.device
    n_samples, n_pi, n_elites = config.num_samples, config.num_pi_trajs, config.num_elites
    pi_actions = policy_trajectories(model, z, horizon, n_pi, config.min_std, generator) if n_pi else None
    z_all = z.repeat_interleave(n_samples + n_pi, dim=0)  # (B * M, L), M = samples + policy trajectories
    mean = warm_mean.transpose(0, 1).clone()  # (H, B, A)
    std = th.full_like(mean, config.max_std)
    for _ in range(config.iterations):
        noise = th.randn((horizon, batch, n_samples, action_dim), device=device, generator=generator)
        actions = (mean.unsqueeze(2) + std.unsqueeze(2) * noise).clamp(-1.0, 1.0)  # (H, B, S, A)
        if pi_actions is not None:
            actions = th.cat([actions, pi_actions], dim=2)
        value = rollout_value(model, z_all, actions.flatten(1, 2), config.gamma, config.min_std, generator)
        value = value.view(batch, -1).nan_to_num(0.0)  # (B, M)
        elite_value, elite_index = value.topk(n_elites, dim=1)  # (B, E)
        elite_actions = th.gather(actions, 2, elite_index[None, :, :, None].expand(horizon, -1, -1, action_dim))
        score = th.softmax(config.temperature * elite_value, dim=1)  # exp(T (v - max)) normalised
        weights = score[None, :, :, None]  # (1, B, E, 1)
        new_mean = (weights * elite_actions).sum(dim=2)  # (H, B, A)
        new_std = ((weights * (elite_actions - new_mean.unsqueeze(2)) ** 2).sum(dim=2)).sqrt()
        new_std = new_std.clamp(std_floor, config.max_std)
        mean, std = config.momentum * mean + (1.0 - config.momentum) * new_mean, new_std
    chosen = th.multinomial(score, 1, generator=generator).squeeze(1)  # an elite per env, by score
    action = elite_actions[0, th.arange(batch, device=device), chosen]  # (B, A)
    first_std = std[0]
    if explore:
        action = action + first_std * th.randn(action.shape, device=device, generator=generator)
    return action.clamp(-1.0, 1.0), mean.transpose(0, 1), first_std
