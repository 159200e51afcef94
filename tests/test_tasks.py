import pytest
from metaworld.env_dict import ALL_V3_ENVIRONMENTS
from sb3_boos.envs.tasks import HEADLINE_TASKS, METAWORLD_TASKS, TASKS, get_task


def test_catalogue_lists_every_metaworld_v3_task():
    assert [f"{t}-v3" for t in METAWORLD_TASKS] == list(ALL_V3_ENVIRONMENTS)


def test_catalogue_has_the_adroit_tasks_and_headline_tasks():
    assert {"adroit-door", "adroit-hammer", "adroit-pen", "adroit-relocate"} <= set(TASKS)
    assert set(HEADLINE_TASKS) <= set(TASKS)
    assert len(TASKS) == 54


@pytest.mark.parametrize(
    "task, length", [("mw-pick-place", 100), ("adroit-door", 100), ("adroit-hammer", 125), ("adroit-pen", 50),
                     ("adroit-relocate", 100)]
)  # fmt: skip
def test_episode_lengths_follow_modem(task, length):
    assert get_task(task).episode_length == length
    assert get_task(task).env_id == f"BOOS/{task}-v0"


def test_unknown_task_lists_valid_names():
    with pytest.raises(ValueError, match="Unknown task 'mw-pick-plac'.*mw-pick-place.*adroit-door"):
        get_task("mw-pick-plac")
