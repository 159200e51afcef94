"""Expert demonstrations: the ``Demonstrations`` container, shipped demos, collection and rendering.

``load_demos(env)`` renders the shipped expert episodes of a ``BOOS/...`` task for that env's observation settings;
``record_demos(policy, env, n)`` records any policy; ``Demonstrations(observations=..., actions=..., rewards=...)``
wraps arrays of your own.
"""

from sb3_boos.demos.collect import (
    collect_expert_demos,
    demos_for_env,
    load_demos,
    record_demos,
    shipped_demo_path,
    shipped_tasks,
)
from sb3_boos.demos.container import Demonstrations, Episode
from sb3_boos.demos.recording import DemoRecording, EpisodeRecording

__all__ = [
    "DemoRecording",
    "Demonstrations",
    "Episode",
    "EpisodeRecording",
    "collect_expert_demos",
    "demos_for_env",
    "load_demos",
    "record_demos",
    "shipped_demo_path",
    "shipped_tasks",
]
