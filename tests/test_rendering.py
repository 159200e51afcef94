import mujoco
import numpy as np
import pytest
from sb3_boos.envs import rendering
from sb3_boos.envs.manipulation_env import ManipulationEnv


def test_renderer_failure_says_what_to_set(monkeypatch):
    def broken(*args, **kwargs):
        raise mujoco.FatalError("gladLoadGL error")

    monkeypatch.setattr(rendering.mujoco, "Renderer", broken)
    model = mujoco.MjModel.from_xml_string("<mujoco><worldbody><geom size='1'/></worldbody></mujoco>")
    with pytest.raises(RuntimeError, match="MUJOCO_GL=egl.*libegl1.*MUJOCO_GL=osmesa.*libosmesa6"):
        rendering.FastRenderer(model, 84, 84, camera=-1)


def test_frame_of_a_stored_state_equals_the_live_frame():
    env = ManipulationEnv("mw-pick-place")
    env.reset(seed=0)
    state = env.get_sim_state()
    before = env.render_frame()
    for _ in range(5):
        env.step(np.ones(4, np.float32))
    assert np.abs(env.render_frame().astype(int) - before).max() > 0
    np.testing.assert_array_equal(env.render_frame(state), before)
    env.close()


def test_expensive_effects_are_off():
    env = ManipulationEnv("adroit-door")
    renderer = env._renderer._renderer
    assert env._sim.model.vis.quality.offsamples == 0
    assert not renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW]
    assert not renderer.scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION]
    env.close()


def test_mujoco_gl_defaults_to_egl_and_a_choice_is_kept():
    import os
    import subprocess
    import sys

    code = "import os, sb3_boos.envs; print(os.environ['MUJOCO_GL'])"
    environ = {k: v for k, v in os.environ.items() if k != "MUJOCO_GL"}
    assert subprocess.run([sys.executable, "-c", code], env=environ, capture_output=True, text=True).stdout.strip() == "egl"
    environ["MUJOCO_GL"] = "osmesa"
    result = subprocess.run([sys.executable, "-c", code], env=environ, capture_output=True, text=True)
    if result.returncode == 0:  # OSMesa is installed here: the user's choice is kept
        assert result.stdout.strip() == "osmesa"
    else:  # it is not: the error names both backends and the missing package
        assert "MUJOCO_GL='osmesa'" in result.stderr and "libosmesa6" in result.stderr and "MUJOCO_GL=egl" in result.stderr
