"""The catalogue of tasks: names, episode lengths and default cameras.

Kept free of simulator imports so that registering the ids costs nothing.
"""

from __future__ import annotations

from dataclasses import dataclass

# Meta-World v3 task names, in metaworld.env_dict.ALL_V3_ENVIRONMENTS order (a test keeps the two in step).
METAWORLD_TASKS: tuple[str, ...] = (
    "assembly", "basketball", "bin-picking", "box-close", "button-press-topdown", "button-press-topdown-wall",
    "button-press", "button-press-wall", "coffee-button", "coffee-pull", "coffee-push", "dial-turn", "disassemble",
    "door-close", "door-lock", "door-open", "door-unlock", "hand-insert", "drawer-close", "drawer-open",
    "faucet-open", "faucet-close", "hammer", "handle-press-side", "handle-press", "handle-pull-side", "handle-pull",
    "lever-pull", "pick-place-wall", "pick-out-of-hole", "pick-place", "plate-slide", "plate-slide-side",
    "plate-slide-back", "plate-slide-back-side", "peg-insert-side", "peg-unplug-side", "soccer", "stick-push",
    "stick-pull", "push", "push-wall", "push-back", "reach", "reach-wall", "shelf-place", "sweep-into", "sweep",
    "window-open", "window-close",
)  # fmt: skip

# Episode length in agent steps (MoDem's; relocate follows door).
ADROIT_EPISODE_LENGTHS: dict[str, int] = {"door": 100, "hammer": 125, "pen": 50, "relocate": 100}
METAWORLD_EPISODE_LENGTH = 100

# A free camera of ours: the built-in Meta-World corner cameras render upside down with MuJoCo's renderer.
METAWORLD_DEFAULT_CAMERA = "boos_corner"
METAWORLD_CAMERAS = ("boos_corner", "corner", "corner2", "corner3", "corner4", "topview", "behindGripper", "gripperPOV")
# 'fixed' frames the hand and the object at 84 px; 'vil_camera' (MoDem's) makes them a few pixels wide.
ADROIT_DEFAULT_CAMERA = "fixed"
ADROIT_CAMERAS = {
    "door": ("fixed", "vil_camera"),
    "hammer": ("fixed", "vil_camera"),
    "pen": ("fixed", "vil_camera", "view_1", "view_2", "view_3", "view_4", "view_5"),
    "relocate": ("fixed", "vil_camera"),
}


@dataclass(frozen=True)
class TaskSpec:
    """What the registry and the env need to know about one task.

    :param name: our task name, e.g. ``"mw-pick-place"`` or ``"adroit-door"``
    :param suite: ``"metaworld"`` or ``"adroit"``
    :param task: the suite's own task name, e.g. ``"pick-place"`` or ``"door"``
    :param episode_length: agent steps per episode (after action repeat)
    :param default_camera: the camera used when none is given
    :param cameras: every camera name the task accepts
    """

    name: str
    suite: str
    task: str
    episode_length: int
    default_camera: str
    cameras: tuple[str, ...]

    @property
    def env_id(self) -> str:
        """The Gymnasium id, e.g. ``"BOOS/mw-pick-place-v0"``."""
        return f"BOOS/{self.name}-v0"


def _build_catalogue() -> dict[str, TaskSpec]:
    specs = [
        TaskSpec(f"mw-{t}", "metaworld", t, METAWORLD_EPISODE_LENGTH, METAWORLD_DEFAULT_CAMERA, METAWORLD_CAMERAS)
        for t in METAWORLD_TASKS
    ]
    specs += [
        TaskSpec(f"adroit-{t}", "adroit", t, length, ADROIT_DEFAULT_CAMERA, ADROIT_CAMERAS[t])
        for t, length in ADROIT_EPISODE_LENGTHS.items()
    ]
    return {spec.name: spec for spec in specs}


TASKS: dict[str, TaskSpec] = _build_catalogue()
HEADLINE_TASKS = ("mw-pick-place", "mw-box-close", "mw-assembly", "adroit-door", "adroit-hammer", "adroit-pen")


def get_task(name: str) -> TaskSpec:
    """Look a task up by our name (``"mw-pick-place"``), raising a ``ValueError`` that lists the valid names."""
    try:
        return TASKS[name]
    except KeyError:
        raise ValueError(f"Unknown task {name!r}. Valid tasks: {', '.join(TASKS)}.") from None
