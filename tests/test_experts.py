import metaworld.policies
from sb3_boos.envs.tasks import METAWORLD_TASKS, TASKS

from sb3_boos.demos.experts import expert_for, metaworld_policy_name


def test_every_metaworld_task_has_a_scripted_policy():
    for task in METAWORLD_TASKS:
        assert hasattr(metaworld.policies, metaworld_policy_name(task)), task


def test_every_task_has_an_expert():
    for spec in TASKS.values():
        expert, name = expert_for(spec)
        assert callable(expert) and name
