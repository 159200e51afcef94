"""TD-MPC policies for SB3: the world model, its EMA target, and MPPI planning inside ``_predict``."""

from __future__ import annotations

import copy
from collections.abc import Sequence
from typing import Any

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.type_aliases import PyTorchObs, Schedule

from sb3_boos.tdmpc.compiled import compile_world_model
from sb3_boos.tdmpc.planner import PlannerConfig, plan
from sb3_boos.tdmpc.precision import compute_precision, resolve_precision
from sb3_boos.tdmpc.world_model import REFERENCE_CNN, WorldModel

ACT_WITH = ("plan", "prior")


class TDMPCPolicy(BasePolicy):
    """World model + MPPI planner. ``predict`` plans (``act_with="plan"``) or runs the policy prior (``"prior"``).

    The plan's mean is warm-started from the previous step of the same env and reset at episode starts: pass
    ``episode_start`` to ``predict`` (``evaluate_policy`` and ``EvalCallback`` do; ``TDMPC_BOOS.learn`` does it
    itself). Deterministic plans draw their samples from a generator reseeded with ``planning_seed`` at every call,
    every env of a batch the same draws, so the same observation and warm start always give the same action, whether
    the env is planned alone or in a batch (up to the rounding of batched matmuls).

    :param observation_space: observation space
    :param action_space: Box action space
    :param lr_schedule: learning rate schedule (constant in TD-MPC)
    :param latent_dim: size of the latent z
    :param mlp_dim: hidden width of dynamics, reward, policy and Q
    :param enc_dim: hidden width of the state and proprio encoders
    :param cnn_layers: ``(channels, kernel, stride)`` of each pixel-encoder convolution (TD-MPC's for 84 px)
    :param iterations: MPPI iterations
    :param num_samples: sampled action sequences per iteration
    :param num_elites: elites kept per iteration
    :param mixture_coef: fraction of ``num_samples`` added as policy-prior trajectories (``int(0.05 * 512)`` = 25)
    :param num_pi_trajs: the number of policy-prior trajectories itself; overrides ``mixture_coef`` when given
    :param temperature: MPPI temperature (multiplies the elite values in the softmax)
    :param momentum: weight of the previous mean in each MPPI update
    :param min_std: noise std of the policy prior in planning, in the TD target and the policy loss
    :param max_std: initial and maximal sampling std
    :param horizon: maximal planning horizon (the horizon schedule grows to it)
    :param gamma: discount of planned returns
    :param act_with: ``"plan"`` (MPPI) or ``"prior"`` (the policy prior alone: the BC-only configuration)
    :param planning_seed: seed of deterministic plans
    :param precision: ``"fp32"``, ``"bf16"`` (bf16 GEMMs and convolutions over fp32 weights) or ``"auto"`` (bf16
        where the device has bf16 matrix units; the default), for planning and for the algorithm's updates
        (:mod:`sb3_boos.tdmpc.precision`); set it on ``TDMPC_BOOS``, which passes it here
    :param compile_mode: ``torch.compile`` mode of the world model's per-step functions (``"default"``,
        ``"reduce-overhead"``: CUDA graphs on GPUs, ``"max-autotune"``), or None for eager execution
        (:mod:`sb3_boos.tdmpc.compiled`; tens of seconds of compiling at the first calls)
    :param optimizer_class: optimizer of the model and of the policy prior
    :param optimizer_kwargs: its keyword arguments
    """

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Box,
        lr_schedule: Schedule,
        latent_dim: int = 50,
        mlp_dim: int = 512,
        enc_dim: int = 256,
        cnn_layers: Sequence[tuple[int, int, int]] = REFERENCE_CNN,
        iterations: int = 6,
        num_samples: int = 512,
        num_elites: int = 64,
        mixture_coef: float = 0.05,
        num_pi_trajs: int | None = None,
        temperature: float = 0.5,
        momentum: float = 0.1,
        min_std: float = 0.05,
        max_std: float = 2.0,
        horizon: int = 5,
        gamma: float = 0.99,
        act_with: str = "plan",
        planning_seed: int = 0,
        precision: str = "auto",
        compile_mode: str | None = None,
        optimizer_class: type[th.optim.Optimizer] = th.optim.Adam,
        optimizer_kwargs: dict[str, Any] | None = None,
    ) -> None:
        super().__init__(
            observation_space, action_space, optimizer_class=optimizer_class, optimizer_kwargs=optimizer_kwargs,
            squash_output=True, normalize_images=False,
        )  # fmt: skip
        if act_with not in ACT_WITH:
            raise ValueError(f"Invalid act_with={act_with!r}. Valid values: {', '.join(map(repr, ACT_WITH))}.")
        if num_pi_trajs is None:
            num_pi_trajs = int(mixture_coef * num_samples)  # TD-MPC's rounding
        if not isinstance(num_pi_trajs, int) or isinstance(num_pi_trajs, bool) or num_pi_trajs < 0:
            raise ValueError(f"num_pi_trajs must be an integer >= 0, got {num_pi_trajs!r}.")
        if num_elites > num_samples + num_pi_trajs:
            raise ValueError(f"num_elites ({num_elites}) exceeds the trajectories planned per iteration.")
        resolve_precision(precision, "cpu")  # a clear error for an unknown name; "auto" is resolved per device
        self.precision = precision
        self._resolved_precision: tuple[th.device, str] | None = None
        self.compile_mode = compile_mode
        self.act_with = act_with
        self.horizon = horizon
        self.planning_seed = planning_seed
        self.planner = PlannerConfig(
            iterations, num_samples, num_elites, num_pi_trajs, temperature, momentum, max_std,
            min_std, gamma,
        )  # fmt: skip
        self.net_args = dict(latent_dim=latent_dim, mlp_dim=mlp_dim, enc_dim=enc_dim, cnn_layers=tuple(cnn_layers))
        self.action_dim = int(np.prod(action_space.shape))
        self.model = WorldModel(observation_space, self.action_dim, **self.net_args)
        self.target = copy.deepcopy(self.model).requires_grad_(False)
        if compile_mode is not None:  # after the copy: compiled functions are per instance
            compile_world_model(self.model, compile_mode)
            compile_world_model(self.target, compile_mode)
        self.optimizer = self.optimizer_class(self.model.parameters(), lr=lr_schedule(1), **self.optimizer_kwargs)
        self.pi_optimizer = self.optimizer_class(self.model.policy.parameters(), lr=lr_schedule(1), **self.optimizer_kwargs)
        # Set by the algorithm from its schedules; these defaults are the fully-trained values.
        self.planning_horizon = horizon
        self.planning_std = min_std
        self.last_plan_std = 0.0
        self._warm_mean: th.Tensor | None = None  # (n_envs, H, A)
        self._explore_generator: th.Generator | None = None

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        p = self.planner
        data.update(
            lr_schedule=self._dummy_schedule, **self.net_args, iterations=p.iterations, num_samples=p.num_samples,
            num_elites=p.num_elites, num_pi_trajs=p.num_pi_trajs, temperature=p.temperature,
            momentum=p.momentum, min_std=p.min_std, max_std=p.max_std, horizon=self.horizon, gamma=p.gamma,
            act_with=self.act_with, planning_seed=self.planning_seed, precision=self.precision,
            compile_mode=self.compile_mode,
        )  # fmt: skip
        return data

    @property
    def resolved_precision(self) -> str:
        """``"fp32"`` or ``"bf16"``: :attr:`precision` resolved for the device the policy is on."""
        if self._resolved_precision is None or self._resolved_precision[0] != self.device:
            self._resolved_precision = (self.device, resolve_precision(self.precision, self.device))
        return self._resolved_precision[1]

    @staticmethod
    def _dummy_schedule(_: float) -> float:
        return 0.0

    def forward(self, obs: PyTorchObs, deterministic: bool = False) -> th.Tensor:
        return self._predict(obs, deterministic)

    def reset_plan(self, env_mask: np.ndarray | None = None) -> None:
        """Forget the warm-started plan of the envs in ``env_mask`` (all when None): their episodes start anew."""
        if self._warm_mean is None or env_mask is None or len(env_mask) != self._warm_mean.shape[0]:
            self._warm_mean = None
        else:
            mask = th.as_tensor(np.asarray(env_mask, dtype=bool), device=self._warm_mean.device)
            self._warm_mean[mask] = 0.0

    def get_plan_state(self) -> th.Tensor | None:
        """The warm-start state of the envs being planned for (a copy); give it back with :meth:`set_plan_state`."""
        return None if self._warm_mean is None else self._warm_mean.clone()

    def set_plan_state(self, state: th.Tensor | None) -> None:
        """Restore a state from :meth:`get_plan_state`, e.g. after planning for other (evaluation) envs."""
        self._warm_mean = None if state is None else state.clone()

    def predict(
        self,
        observation: np.ndarray | dict[str, np.ndarray],
        state: tuple[np.ndarray, ...] | None = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = False,
    ) -> tuple[np.ndarray, tuple[np.ndarray, ...] | None]:
        """Plan actions; ``episode_start`` resets the warm start of those envs. Returns ``(actions, None)``."""
        if episode_start is not None:
            self.reset_plan(np.asarray(episode_start, dtype=bool).reshape(-1))
        return super().predict(observation, state, None, deterministic)

    def _predict(self, observation: PyTorchObs, deterministic: bool = False) -> th.Tensor:
        with compute_precision(self.resolved_precision, self.device):
            z = self.model.encode(observation)
            if self.act_with == "prior":
                std = 0.0 if deterministic else self.planner.min_std
                return self.model.pi(z, std, None if deterministic else self._generator(False)).float()
            batch, horizon = z.shape[0], self.planning_horizon
            warm = self._warm_start(batch, horizon, z.device)
            action, mean, first_std = plan(
                self.model, z, warm, horizon, self.planning_std, self.planner, self._generator(deterministic),
                explore=not deterministic, shared_noise=deterministic,
            )  # fmt: skip
        self._warm_mean = mean
        self.last_plan_std = first_std.mean()
        return action

    def _warm_start(self, batch: int, horizon: int, device: th.device) -> th.Tensor:
        warm = th.zeros(batch, horizon, self.action_dim, device=device)
        previous = self._warm_mean
        if previous is not None and previous.shape[0] == batch:
            steps = min(horizon, previous.shape[1]) - 1  # shift by one step: the first action was executed
            if steps > 0:
                warm[:, :steps] = previous[:, 1 : steps + 1]
        return warm

    def _generator(self, deterministic: bool) -> th.Generator:
        if deterministic:
            return th.Generator(device=self.device).manual_seed(self.planning_seed)
        if self._explore_generator is None or self._explore_generator.device != th.device(self.device):
            self._explore_generator = th.Generator(device=self.device).manual_seed(self.planning_seed + 1)
        return self._explore_generator

    def soft_update_target(self, tau: float) -> None:
        """EMA of the whole model into the target: ``target <- (1 - tau) target + tau model``."""
        with th.no_grad():
            th._foreach_lerp_(list(self.target.parameters()), list(self.model.parameters()), tau)

    def copy_to_target(self) -> None:
        """Make the target an exact copy of the model (after BC pre-training)."""
        self.target.load_state_dict(self.model.state_dict())


MlpPolicy = TDMPCPolicy
CnnPolicy = TDMPCPolicy
MultiInputPolicy = TDMPCPolicy
