import gymnasium as gym
import numpy as np
import pytest
import torch as th

from sb3_boos.evaluation import evaluate_episodes, evaluate_success, evaluation_seed
from sb3_boos.tdmpc.tdmpc import TDMPC_BOOS

TINY = dict(latent_dim=8, mlp_dim=32, enc_dim=16, num_samples=16, num_elites=4, iterations=2)


@pytest.fixture(autouse=True)
def one_thread():
    threads = th.get_num_threads()
    th.set_num_threads(1)  # tiny networks: threads only cost time
    yield
    th.set_num_threads(threads)


class ActionLog(gym.Wrapper):
    """Records the actions of every episode by its reset seed."""

    def __init__(self, env, log):
        super().__init__(env)
        self.log, self.seed = log, None

    def reset(self, *, seed=None, options=None):
        self.seed = seed
        self.log[seed] = []
        return self.env.reset(seed=seed, options=options)

    def step(self, action):
        self.log[self.seed].append(np.array(action))
        return self.env.step(action)


def model_and_envs(n_envs, log=None, **policy_kwargs):
    log = {} if log is None else log
    envs = [ActionLog(gym.make("BOOS/point-reach-v0", obs_mode="state"), log) for _ in range(n_envs)]
    model = TDMPC_BOOS("MlpPolicy", envs[0], demos=2, learning_starts=0, buffer_size=100, horizon=3, seed=1,
                       bc_steps=150, bc_learning_rate=3e-3, policy_kwargs={**TINY, **policy_kwargs})  # fmt: skip
    model.pretrain_bc()
    generator = th.Generator().manual_seed(0)
    with th.no_grad():  # reward and value heads that tell plans apart (they start at zero)
        for parameter in model.policy.model.parameters():
            parameter.add_(0.3 * th.randn(parameter.shape, generator=generator))
    model.num_timesteps = 10_000  # full planning horizon
    model._update_planner_schedules()
    return model, envs


@pytest.mark.parametrize("act_with, precision", [("plan", "fp32"), ("plan", "bf16"), ("prior", "fp32")])
def test_batched_evaluation_equals_sequential_evaluation_on_the_same_seeds(act_with, precision):
    sequential_actions, batched_actions = {}, {}
    model, envs = model_and_envs(5, sequential_actions, act_with=act_with, precision=precision)
    sequential = evaluate_episodes(model, envs[:1], 7, seed=3)
    for env in envs:
        env.log = batched_actions
    batched = evaluate_episodes(model, envs, 7, seed=3)  # a wave of 5 episodes, then one of 2
    assert sorted(batched_actions) == sorted(sequential_actions) == [evaluation_seed(3, i) for i in range(7)]
    for seed, actions in sequential_actions.items():
        # Equal up to the rounding of a matmul's rows, which can depend on the batch's size (~1e-6 in fp32 here).
        np.testing.assert_allclose(np.stack(batched_actions[seed]), np.stack(actions), atol=1e-5, err_msg=f"seed {seed}")
    np.testing.assert_allclose(batched.returns, sequential.returns, atol=1e-4)
    np.testing.assert_array_equal(batched.successes, sequential.successes)
    assert sequential.lengths.tolist() == batched.lengths.tolist() == [25] * 7
    every = np.concatenate([np.stack(actions) for actions in sequential_actions.values()])
    assert len(np.unique(every.round(4), axis=0)) > 50, "the plans act, and vary"


def test_episodes_use_fixed_seeds_and_sticky_success():
    model, envs = model_and_envs(1, act_with="prior")
    row = evaluate_episodes(model, envs, 3, seed=0, timesteps=500)
    assert row.timesteps == 500 and row.env_steps == 500
    env = envs[0]
    for episode in range(3):  # replay each episode: success anywhere in it counts
        obs, _ = env.reset(seed=evaluation_seed(0, episode))
        reached = False
        for _ in range(25):
            action, _ = model.predict(obs[None], deterministic=True)
            obs, reward, _, _, info = env.step(action[0])
            reached |= reward > 0
        assert row.successes[episode] == reached
    assert evaluate_success(model, env, 3, seed=0) == (row.success_rate, row.mean_return)


def test_evaluation_leaves_the_training_envs_warm_start_untouched():
    model, envs = model_and_envs(3)
    warm = th.randn(1, 3, 2)
    model.policy.set_plan_state(warm)
    evaluate_episodes(model, envs, 3, seed=0)
    assert th.equal(model.policy.get_plan_state(), warm)


def test_a_deterministic_plan_does_not_depend_on_the_batch_but_exploration_does():
    model, envs = model_and_envs(2)
    obs = np.stack([env.reset(seed=s)[0] for env, s in zip(envs, (0, 1))])
    starts = np.ones(2, bool)
    alone = [model.predict(obs[i : i + 1], episode_start=starts[:1], deterministic=True)[0][0] for i in range(2)]
    together, _ = model.predict(obs, episode_start=starts, deterministic=True)
    np.testing.assert_allclose(together, np.stack(alone), atol=1e-5)
    assert not np.allclose(alone[0], alone[1], atol=1e-3), "different observations, different plans"
    same = np.stack([obs[0], obs[0]])
    explored, _ = model.predict(same, episode_start=starts, deterministic=False)
    assert not np.allclose(explored[0], explored[1], atol=1e-3), "exploring envs draw their own noise"
