"""Fast offscreen MuJoCo rendering for CPU-only machines.

MuJoCo's defaults (4x multisampling, a 4096 shadow map, reflections) cost ~13 frames/s on Mesa's software
rasteriser; with those three off the same 84 px frame renders 8-20 times faster and looks the same to a
convolutional encoder.
"""

from __future__ import annotations

import atexit
import weakref

import mujoco
import numpy as np
from sb3_boos.envs.gl_backend import renderer_error_hint

# Enough to restore everything a camera can see, including the mocap-driven Sawyer hand.
SIM_STATE_SPEC = mujoco.mjtState.mjSTATE_FULLPHYSICS | mujoco.mjtState.mjSTATE_MOCAP_POS | mujoco.mjtState.mjSTATE_MOCAP_QUAT


def get_sim_state(model: mujoco.MjModel, data: mujoco.MjData) -> np.ndarray:
    """Physics state (time, qpos, qvel, act, mocap pose, ...) as one float64 vector, shape ``(n_state,)``."""
    state = np.empty(mujoco.mj_stateSize(model, SIM_STATE_SPEC), dtype=np.float64)
    mujoco.mj_getState(model, data, state, SIM_STATE_SPEC)
    return state


class FastRenderer:
    """Renders RGB frames of a MuJoCo model from a physics state, with the costly effects off.

    It draws from its own scratch ``MjData``: the state is copied in and forwarded, so the frame shows exactly the
    given state (Adroit's ``step`` ends on ``mj_step``, which leaves the simulator's own kinematics one substep behind).

    :param model: the MuJoCo model (shared with the simulator, so scene changes made at reset are seen)
    :param height: image height in pixels
    :param width: image width in pixels
    :param camera: camera name in the model, or an ``mujoco.MjvCamera`` for a free camera
    """

    def __init__(self, model: mujoco.MjModel, height: int, width: int, camera: str | mujoco.MjvCamera) -> None:
        self.model = model
        model.vis.quality.offsamples = 0
        # The offscreen buffer is cleared whole every frame: sized to the image it renders ~20% faster than 640x480.
        buffer_size = model.vis.global_.offwidth, model.vis.global_.offheight
        model.vis.global_.offwidth, model.vis.global_.offheight = width, height
        try:
            self._renderer = mujoco.Renderer(model, height=height, width=width)
        except Exception as error:  # the GL backends raise several unrelated types
            raise RuntimeError(renderer_error_hint()) from error
        finally:
            model.vis.global_.offwidth, model.vis.global_.offheight = buffer_size
        _LIVE_RENDERERS.add(self)
        _register_exit_hook()
        flags = self._renderer.scene.flags
        flags[mujoco.mjtRndFlag.mjRND_SHADOW] = False
        flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = False
        self._scratch = mujoco.MjData(model)
        self.camera = camera

    def render_state(self, state: np.ndarray) -> np.ndarray:
        """Frame of the given physics state (from :func:`get_sim_state`), uint8 ``(height, width, 3)``."""
        mujoco.mj_setState(self.model, self._scratch, state, SIM_STATE_SPEC)
        mujoco.mj_forward(self.model, self._scratch)
        self._renderer.update_scene(self._scratch, camera=self.camera)
        return self._renderer.render()

    def render(self, data: mujoco.MjData) -> np.ndarray:
        """Frame of the simulator's current state, uint8 ``(height, width, 3)``."""
        return self.render_state(get_sim_state(self.model, data))

    def close(self) -> None:
        """Free the GL context."""
        self._renderer.close()
        _LIVE_RENDERERS.discard(self)


_LIVE_RENDERERS: weakref.WeakSet[FastRenderer] = weakref.WeakSet()
_exit_hook_registered = False


def _close_live_renderers() -> None:
    for renderer in list(_LIVE_RENDERERS):
        renderer.close()


def _register_exit_hook() -> None:
    # Left to garbage collection, contexts are freed after EGL has shut down and print tracebacks at exit. MuJoCo
    # registers its eglTerminate when the first context opens; a hook registered after it runs before it.
    global _exit_hook_registered
    if not _exit_hook_registered:
        atexit.register(_close_live_renderers)
        _exit_hook_registered = True
