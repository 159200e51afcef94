import gymnasium as gym
import numpy as np
import pytest
from sb3_boos.envs.tasks import METAWORLD_TASKS, TASKS

import sb3_boos  # noqa: F401


def test_every_task_is_registered_with_its_episode_length():
    for spec in TASKS.values():
        assert gym.spec(spec.env_id).max_episode_steps == spec.episode_length


def test_module_prefixed_id_works():
    env = gym.make("sb3_boos.envs:BOOS/mw-reach-v0", obs_mode="state")
    assert env.observation_space.shape == (39,)
    env.close()


@pytest.mark.parametrize("task", METAWORLD_TASKS)
def test_every_metaworld_task_resets_and_steps_in_state_mode(task):
    env = gym.make(f"BOOS/mw-{task}-v0", obs_mode="state")
    obs, info = env.reset(seed=0)
    assert obs.shape == (39,) and obs.dtype == np.float32
    obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
    assert reward in (0.0, 1.0) and not terminated and not truncated
    assert set(info) >= {"success", "is_success"}
    env.close()


def test_bad_keyword_lists_the_valid_ones():
    with pytest.raises(TypeError, match=r"Unknown keyword\(s\) \['obs_type'\].*obs_mode.*reward_mode.*camera"):
        gym.make("BOOS/mw-reach-v0", obs_type="state")


def test_unknown_id_is_an_error():
    with pytest.raises(gym.error.Error):
        gym.make("BOOS/mw-pick-plac-v0")


def test_importing_the_envs_loads_neither_torch_nor_the_algorithm():
    import subprocess
    import sys

    code = "import sys, sb3_boos.envs; print('torch' in sys.modules, 'stable_baselines3' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split()
    assert out == ["False", "False"]
