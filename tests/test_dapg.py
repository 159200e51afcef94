from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

from sb3_boos.demos.dapg import ADROIT_EXPERT_TASKS, DAPGExpert, convert_pickle

SHARED = Path(__file__).resolve().parents[2] / "shared" / "experts" / "adroit"


@pytest.mark.skipif(not SHARED.is_dir(), reason="the published DAPG pickles are not beside this checkout")
@pytest.mark.parametrize("task", ADROIT_EXPERT_TASKS)
def test_shipped_weights_are_the_converted_pickles(task):
    converted = convert_pickle(SHARED / f"{task}-v0.pickle")
    shipped = DAPGExpert(task).params
    assert set(converted) == set(shipped)
    for key in converted:
        np.testing.assert_array_equal(converted[key], shipped[key])


@pytest.mark.parametrize("task", ["door", "hammer"])
def test_expert_solves_its_task(task):
    env = gym.make(f"BOOS/adroit-{task}-v0", obs_mode="state")
    expert = DAPGExpert(task)
    env.reset(seed=0)
    success = False
    for _ in range(60):
        action = expert(env.unwrapped.state_observation)
        assert action.shape == env.action_space.shape and np.abs(action).max() <= 1
        success = env.step(action)[4]["success"] or success
    assert success


def test_unknown_task_lists_valid_ones():
    with pytest.raises(ValueError, match="No DAPG expert for 'cube'. Valid: door, hammer, pen, relocate"):
        DAPGExpert("cube")
