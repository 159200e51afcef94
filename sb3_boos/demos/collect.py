"""Collecting expert episodes as demo recordings, and recording any policy as ``Demonstrations``."""

from __future__ import annotations

from collections.abc import Callable
from importlib import metadata, resources
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from tqdm.auto import tqdm

from sb3_boos.demos.container import Demonstrations
from sb3_boos.demos.experts import expert_for
from sb3_boos.demos.recording import DemoRecording, EpisodeRecording, base_env, find_manipulation_env
from sb3_boos.envs import ManipulationEnv, PointReachEnv


def _versions() -> dict[str, str]:
    found = {}
    for package in ("mujoco", "metaworld", "gymnasium-robotics", "gymnasium"):
        try:
            found[package] = metadata.version(package)
        except metadata.PackageNotFoundError:
            pass
    return found


def collect_expert_demos(
    env_id: str, n: int = 5, seed: int = 0, max_attempts: int | None = None, progress: bool = True, **env_kwargs: Any
) -> tuple[DemoRecording, dict[str, int]]:
    """Roll out the task's expert from seeds ``seed, seed + 1, ...`` and keep the first ``n`` episodes that succeed at
    their last step.

    :param env_id: a ``BOOS/...`` id
    :param n: episodes to keep
    :param seed: first reset seed
    :param max_attempts: give up after this many episodes (default ``4 * n + 10``)
    :param progress: show a progress bar
    :param env_kwargs: passed to ``gym.make`` (e.g. ``action_repeat``); the observation mode is always ``"state"``
    :return: the recording and ``{"attempts", "kept", "succeeded_at_any_step"}``
    """
    if n < 1:
        raise ValueError(f"n must be >= 1, got {n}.")
    env = gym.make(env_id, **{**env_kwargs, "obs_mode": "state"})
    base = find_manipulation_env(env)
    expert, expert_name = expert_for(base.task)
    max_attempts = 4 * n + 10 if max_attempts is None else max_attempts
    kept: list[EpisodeRecording] = []
    attempts = any_success = 0
    bar = tqdm(total=n, desc=f"collecting {env_id}", unit="demo", disable=not progress)
    while len(kept) < n and attempts < max_attempts:
        episode = _run_episode(env, base, expert, seed + attempts)
        attempts += 1
        any_success += bool(episode.successes.any())
        if episode.successes[-1]:
            kept.append(episode)
            bar.update(1)
        bar.set_postfix(expert_success=f"{len(kept)}/{attempts}")
    bar.close()
    env.close()
    if len(kept) < n:
        raise RuntimeError(
            f"The expert of {env_id} succeeded at the last step in only {len(kept)} of {attempts} episodes; "
            f"asked for {n}. Raise max_attempts or collect fewer."
        )
    settings = {
        "expert": expert_name,
        "episode_length": kept[0].length,
        "first_seed": seed,
        "attempts": attempts,
        "kept": "episodes that succeed at their last step",
        "versions": _versions(),
    }
    stats = {"attempts": attempts, "kept": len(kept), "succeeded_at_any_step": any_success}
    return DemoRecording(base.task.name, base.action_repeat, kept, settings), stats


def _run_episode(env: gym.Env, base: Any, expert: Callable, seed: int) -> EpisodeRecording:
    env.reset(seed=seed)
    scene = base.get_scene()
    states, state_obs, proprio = [base.get_sim_state()], [base.state_observation], [base.proprio_observation]
    actions, rewards, successes = [], [], []
    done = False
    while not done:
        action = expert(base.state_observation)
        _, _, terminated, truncated, info = env.step(action)
        done = terminated or truncated
        actions.append(np.clip(action, -1.0, 1.0))
        rewards.append(base.last_dense_reward)
        successes.append(info["success"])
        states.append(base.get_sim_state())
        state_obs.append(base.state_observation)
        proprio.append(base.proprio_observation)
    return EpisodeRecording(
        seed=seed,
        scene=scene,
        sim_states=np.stack(states),
        state_obs=np.stack(state_obs),
        proprio=np.stack(proprio),
        actions=np.stack(actions).astype(np.float32),
        dense_rewards=np.array(rewards, np.float32),
        successes=np.array(successes, bool),
    )


def shipped_demo_path(task: str) -> Path:
    """Path of the demo recording shipped for a task (e.g. ``"mw-pick-place"``)."""
    return Path(str(resources.files("sb3_boos.demos.data") / f"{task}.npz"))


def shipped_tasks() -> list[str]:
    """Tasks that ship with demonstrations."""
    return sorted(p.name[: -len(".npz")] for p in resources.files("sb3_boos.demos.data").iterdir() if p.name.endswith(".npz"))


def load_demos(env: str | gym.Env | Any, n: int = 5, path: str | Path | None = None) -> Demonstrations:
    """``n`` expert demonstrations rendered for ``env``'s observation space (an id, a made env, wrapped or not, or a
    VecEnv of ``BOOS/...`` envs). ``path`` reads a recording of your own; default the one shipped for the task."""
    made = gym.make(env) if isinstance(env, str) else None
    try:
        base = find_manipulation_env(made or env)
        if path is None:
            path = shipped_demo_path(base.task.name)
            if not path.is_file():
                raise FileNotFoundError(
                    f"No demos ship for {base.task.env_id} (shipped: {', '.join(shipped_tasks())}). Collect them with "
                    f"`python -m sb3_boos.demos collect --env {base.task.env_id} -n {n} --out DIR` and pass "
                    f"path=DIR/{base.task.name}.npz."
                )
        return DemoRecording.load(path).to_demonstrations(made or env, n)
    finally:
        if made is not None:
            made.close()


def record_demos(
    policy: Any,
    env: gym.Env,
    n: int,
    deterministic: bool = True,
    require_success: bool = True,
    max_attempts: int | None = None,
    seed: int | None = None,
) -> Demonstrations:
    """Roll out an SB3 model (anything with ``predict``) or a callable ``obs -> action`` in a Gymnasium env.

    :param policy: an SB3 model or policy, or a function of one observation returning one action
    :param env: a (non-vectorised) Gymnasium env
    :param n: episodes to keep
    :param deterministic: passed to ``predict``
    :param require_success: keep only episodes whose last ``info["is_success"]`` is true
    :param max_attempts: give up after this many episodes (default ``4 * n + 10``)
    :param seed: seed of the first reset (then ``seed + 1``, ...)
    """
    act = (lambda obs: policy.predict(obs, deterministic=deterministic)[0]) if hasattr(policy, "predict") else policy
    max_attempts = 4 * n + 10 if max_attempts is None else max_attempts
    observations, actions, rewards, terminated = [], [], [], []
    attempts = 0
    while len(actions) < n and attempts < max_attempts:
        obs, _ = env.reset(seed=None if seed is None else seed + attempts)
        attempts += 1
        episode_obs, episode_actions, episode_rewards = [obs], [], []
        done, info, term = False, {}, False
        while not done:
            action = np.asarray(act(obs))
            obs, reward, term, truncated, info = env.step(action)
            episode_obs.append(obs)
            episode_actions.append(action)
            episode_rewards.append(reward)
            done = term or truncated
        if require_success and "is_success" not in info:
            raise ValueError("require_success=True needs an env whose info has 'is_success'; pass require_success=False.")
        if require_success and not info["is_success"]:
            continue
        observations.append(_stack_observations(episode_obs))
        actions.append(np.stack(episode_actions))
        rewards.append(np.array(episode_rewards, np.float32))
        terminated.append(term)
    if len(actions) < n:
        raise RuntimeError(f"Only {len(actions)} of {attempts} episodes succeeded; asked for {n}.")
    return Demonstrations(observations, actions, rewards, terminated, metadata={"source": "record_demos"})


def _stack_observations(rows: list[Any]) -> np.ndarray | dict[str, np.ndarray]:
    if isinstance(rows[0], dict):
        return {key: np.stack([row[key] for row in rows]) for key in rows[0]}
    return np.stack(rows)


def demos_for_env(env: Any, n: int) -> Demonstrations:
    """``n`` expert demos fitting ``env``: the shipped recordings of a ``BOOS/mw-*`` or ``BOOS/adroit-*`` task, or
    fresh rollouts of the scripted expert of ``BOOS/point-reach-v0``."""
    base = base_env(env)
    if isinstance(base, ManipulationEnv):
        return load_demos(env, n)
    if isinstance(base, PointReachEnv):
        expert_env = gym.make("BOOS/point-reach-v0", **base.init_kwargs)
        return record_demos(lambda obs: expert_env.unwrapped.expert_action(), expert_env, n, seed=0)
    raise TypeError(f"No expert demos are known for {type(base).__name__}; pass demos=Demonstrations(...) instead.")
