"""Choosing MuJoCo's OpenGL backend, and saying what to do when none can start (no mujoco import here)."""

from __future__ import annotations

import os

SYSTEM_PACKAGES = {"egl": "libegl1 and libgl1-mesa-dri", "osmesa": "libosmesa6", "glfw": "libglfw3 and a display"}


def renderer_error_hint() -> str:
    """What to set or install when no OpenGL context can start."""
    backend = os.environ.get("MUJOCO_GL", "")
    missing = SYSTEM_PACKAGES.get(backend.lower(), "an OpenGL library")
    return (
        f"MuJoCo could not start an OpenGL context with MUJOCO_GL={backend!r}; the system package {missing} is probably "
        "missing. Set MUJOCO_GL=egl (needs libegl1, e.g. `apt-get install libegl1 libgl1-mesa-dri`) or MUJOCO_GL=osmesa "
        "(needs libosmesa6) before importing mujoco or sb3_boos. Use obs_mode='state' to run without rendering."
    )


def import_mujoco() -> None:
    """Import mujoco with ``MUJOCO_GL`` defaulting to ``egl``; a backend that fails at import gets the hint above."""
    os.environ.setdefault("MUJOCO_GL", "egl")
    try:
        import mujoco  # noqa: F401
    except Exception as error:  # missing GL libraries surface as AttributeError, OSError, ImportError, ...
        raise ImportError(renderer_error_hint()) from error
