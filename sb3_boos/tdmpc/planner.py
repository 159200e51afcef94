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


def rollout(model: WorldModel, z: th.Tensor, actions: th.Tensor, gamma: float) -> tuple[th.Tensor, th.Tensor]:
    """Discounted predicted return (fp32) and last latent of action sequences: z ``(M, L)``, actions ``(H, M, A)``
    -> ``(M, 1)``, ``(M, L)``."""
    value, discount = th.zeros(z.shape[0], 1, device=z.device), 1.0
    for a in actions:
        z, reward = model.next(z, a)
        value = value + discount * reward  # an fp32 sum whatever the precision of the reward
        discount *= gamma
    return value, z


def discount(gamma: float, steps: int) -> float:
    """``gamma ** steps`` as the rollouts accumulate it (one multiplication per step)."""
    result = 1.0
    for _ in range(steps):
        result *= gamma
    return result


def env_noise(shape: tuple[int, ...], env_dim: int, generator: th.Generator | None, shared: bool,
              device: th.device | str) -> th.Tensor:  # fmt: skip
    """Standard normal noise of ``shape``, whose dimension ``env_dim`` indexes the envs of the batch.

    ``shared``: one env's draw, copied to every env, so that each env of a batch gets exactly the noise it would get
    if it were planned alone from the same generator state (what makes batched deterministic plans equal sequential
    ones). Otherwise the envs draw independent noise (exploration).
    """
    if not shared:
        return th.randn(shape, device=device, generator=generator)
    one_env = shape[:env_dim] + (1,) + shape[env_dim + 1 :]
    return th.randn(one_env, device=device, generator=generator).expand(shape).contiguous()


def prior(model: WorldModel, z: th.Tensor, batch: int, min_std: float, generator: th.Generator | None,
          shared: bool) -> th.Tensor:  # fmt: skip
    """Noisy policy-prior actions of latents ``(B * n, L)``, env-major, -> ``(B * n, A)`` (noise as :func:`env_noise`)."""
    if min_std <= 0:
        return model.pi(z)  # no noise, and nothing drawn from the generator (as WorldModel.pi)
    eps = env_noise((batch, z.shape[0] // batch, model.action_dim), 0, generator, shared, z.device).flatten(0, 1)
    return model.pi(z, min_std, eps=eps)


def pick_elite(score: th.Tensor, generator: th.Generator | None, shared: bool) -> th.Tensor:
    """One elite index per env, drawn by score ``(B, E) -> (B,)``; ``shared``: each env from the same generator
    state, as if it were planned alone."""
    if not shared or generator is None or score.shape[0] == 1:
        return th.multinomial(score, 1, generator=generator).squeeze(1)
    state, picks = generator.get_state(), []
    for row in score:
        generator.set_state(state)
        picks.append(th.multinomial(row[None], 1, generator=generator))
    return th.cat(picks).squeeze(1)


def terminal_value(model: WorldModel, z: th.Tensor, batch: int, min_std: float, generator: th.Generator | None,
                   shared: bool = False) -> th.Tensor:  # fmt: skip
    """``min(Q1, Q2)(z, pi(z, min_std))`` of last latents, env-major: ``(B * M, L) -> (B * M, 1)``."""
    return model.Q(z, prior(model, z, batch, min_std, generator, shared)).min(dim=0).values


def policy_trajectories(model: WorldModel, z: th.Tensor, horizon: int, n: int, gamma: float, min_std: float,
                        generator: th.Generator | None,
                        shared: bool = False) -> tuple[th.Tensor, th.Tensor, th.Tensor]:  # fmt: skip
    """``n`` noisy rollouts of the policy prior per env, with what MPPI needs of them: z ``(B, L)`` -> actions
    ``(H, B, n, A)``, their discounted predicted return ``(B, n, 1)`` and last latents ``(B, n, L)``.

    The actions are drawn once per plan (TD-MPC), so their rollout is the same in every MPPI iteration: the
    return and last latent computed here, while the actions are drawn, stand for it. Only the terminal value, whose
    policy noise is drawn anew, is evaluated per iteration.
    """
    batch = z.shape[0]
    z = z.repeat_interleave(n, dim=0)
    value, discount, actions = th.zeros(z.shape[0], 1, device=z.device), 1.0, []
    for _ in range(horizon):
        a = prior(model, z, batch, min_std, generator, shared)
        actions.append(a)
        z, reward = model.next(z, a)
        value = value + discount * reward
        discount *= gamma
    return th.stack(actions).view(horizon, batch, n, -1), value.view(batch, n, 1), z.view(batch, n, -1)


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
    shared_noise: bool = False,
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
    :param shared_noise: give every env the noise it would get if planned alone (see :func:`env_noise`), so that a
        batch of envs plans as each env would alone; False: independent noise per env
    :return: executed actions ``(B, A)`` in [-1, 1], the final mean ``(B, H, A)`` and the first step's std ``(B, A)``
    """
    batch, action_dim, device = z.shape[0], model.action_dim, z.device
    n_samples, n_pi, n_elites = config.num_samples, config.num_pi_trajs, config.num_elites
    if n_pi:
        pi_actions, pi_value, pi_last = policy_trajectories(
            model, z, horizon, n_pi, config.gamma, config.min_std, generator, shared_noise
        )
    z_samples = z.repeat_interleave(n_samples, dim=0)  # (B * S, L)
    mean = warm_mean.transpose(0, 1).clone()  # (H, B, A)
    std = th.full_like(mean, config.max_std)
    for _ in range(config.iterations):
        noise = env_noise((horizon, batch, n_samples, action_dim), 1, generator, shared_noise, device)
        actions = noise.mul_(std.unsqueeze(2)).add_(mean.unsqueeze(2)).clamp_(-1.0, 1.0)  # (H, B, S, A)
        value, last = rollout(model, z_samples, actions.flatten(1, 2), config.gamma)
        value, last = value.view(batch, n_samples, 1), last.view(batch, n_samples, -1)
        if n_pi:  # per env: the samples, then the policy trajectories (M = S + P), as one batch of terminal values
            actions = th.cat([actions, pi_actions], dim=2)
            value, last = th.cat([value, pi_value], dim=1), th.cat([last, pi_last], dim=1)
        terminal = terminal_value(model, last.flatten(0, 1), batch, config.min_std, generator, shared_noise)
        value = (value.flatten(0, 1) + discount(config.gamma, horizon) * terminal).view(batch, -1).nan_to_num(0.0)  # (B, M)
        elite_value, elite_index = value.topk(n_elites, dim=1)  # (B, E)
        elite_actions = th.gather(actions, 2, elite_index[None, :, :, None].expand(horizon, -1, -1, action_dim))
        score = th.softmax(config.temperature * elite_value, dim=1)  # exp(T (v - max)) normalised
        weights = score[None, :, :, None]  # (1, B, E, 1)
        new_mean = (weights * elite_actions).sum(dim=2)  # (H, B, A)
        new_std = ((weights * (elite_actions - new_mean.unsqueeze(2)) ** 2).sum(dim=2)).sqrt()
        new_std = new_std.clamp(std_floor, config.max_std)
        mean, std = config.momentum * mean + (1.0 - config.momentum) * new_mean, new_std
    chosen = pick_elite(score, generator, shared_noise)
    action = elite_actions[0, th.arange(batch, device=device), chosen]  # (B, A)
    first_std = std[0]
    if explore:
        action = action + first_std * env_noise(tuple(action.shape), 0, generator, shared_noise, device)
    return action.clamp(-1.0, 1.0), mean.transpose(0, 1), first_std
