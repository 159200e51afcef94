"""The expert policies demonstrations are collected from: Meta-World's scripted policies and the DAPG policies."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from sb3_boos.demos.dapg import DAPGExpert
from sb3_boos.envs.tasks import TaskSpec

Expert = Callable[[np.ndarray], np.ndarray]  # state observation (state_dim,) -> action (action_dim,) in [-1, 1]

# Meta-World names its policies after the task, except for this one.
_METAWORLD_POLICY_NAMES = {"peg-insert-side": "SawyerPegInsertionSideV3Policy"}


def metaworld_policy_name(task: str) -> str:
    """Class name in ``metaworld.policies`` of the scripted policy for a Meta-World task (e.g. ``"pick-place"``)."""
    camel = "".join(word.capitalize() for word in task.split("-"))
    return _METAWORLD_POLICY_NAMES.get(task, f"Sawyer{camel}V3Policy")


def expert_for(task: TaskSpec) -> tuple[Expert, str]:
    """The expert of a catalogue task and a short description of it (for the demo files' provenance)."""
    if task.suite == "metaworld":
        import metaworld.policies

        name = metaworld_policy_name(task.task)
        policy = getattr(metaworld.policies, name)()
        return (lambda obs: np.clip(policy.get_action(obs), -1.0, 1.0).astype(np.float32)), f"metaworld.policies.{name}"
    return DAPGExpert(task.task), f"DAPG expert policy {task.task}-v0 (aravindr93/hand_dapg, Apache-2.0), mean action"
