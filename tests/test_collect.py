import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3 import SAC

from sb3_boos.demos import DemoRecording, collect_expert_demos, load_demos, record_demos
from sb3_boos.demos.__main__ import main as demos_cli


def test_collect_keeps_successful_expert_episodes_and_round_trips(tmp_path):
    recording, stats = collect_expert_demos("BOOS/mw-reach-v0", n=2, progress=False)
    assert stats["kept"] == 2 and stats["attempts"] >= 2
    assert all(episode.successes[-1] for episode in recording.episodes)
    assert recording.settings["expert"] == "metaworld.policies.SawyerReachV3Policy"
    path = recording.save(tmp_path / "reach.npz")
    env = gym.make("BOOS/mw-reach-v0", image_size=32)
    demos = load_demos(env, n=2, path=path)
    assert len(demos) == 2 and demos[0].observations.shape == (101, 9, 32, 32)
    env.close()


def test_collect_cli_reports_the_expert_success_rate(tmp_path, capsys):
    demos_cli(["collect", "--env", "BOOS/adroit-relocate-v0", "-n", "1", "--out", str(tmp_path)])
    out = capsys.readouterr().out
    assert "expert success at the last step: 1/1 episodes (100%)" in out
    assert len(DemoRecording.load(tmp_path / "adroit-relocate.npz").episodes) == 1


def test_show_cli_writes_a_contact_sheet_and_a_video(tmp_path):
    sheet, video = tmp_path / "pen.png", tmp_path / "pen.mp4"
    demos_cli(["show", "--env", "BOOS/adroit-pen-v0", "-n", "2", "--out", str(sheet), "--video", str(video),
               "--image-size", "64"])  # fmt: skip
    assert sheet.stat().st_size > 1000 and video.stat().st_size > 1000


def test_collect_cli_rejects_an_unknown_id(tmp_path):
    with pytest.raises(SystemExit, match="Unknown env id 'BOOS/mw-pick-plac-v0'"):
        demos_cli(["collect", "--env", "BOOS/mw-pick-plac-v0", "--out", str(tmp_path)])


def test_record_demos_from_a_callable_keeps_successes_only():
    env = gym.make("BOOS/mw-reach-v0", obs_mode="state")
    import metaworld.policies

    expert = metaworld.policies.SawyerReachV3Policy()
    demos = record_demos(lambda obs: np.clip(expert.get_action(obs), -1, 1), env, n=2, seed=0)
    assert len(demos) == 2 and all(e.rewards[-1] == 1.0 for e in demos)
    with pytest.raises(RuntimeError, match="Only 0 of 2 episodes succeeded"):
        record_demos(lambda obs: np.zeros(4, np.float32), env, n=1, max_attempts=2)


def test_record_demos_from_an_sb3_model():
    env = gym.make("Pendulum-v1", max_episode_steps=20)
    model = SAC("MlpPolicy", env, seed=0)
    demos = record_demos(model, env, n=2, require_success=False, seed=0)
    assert len(demos) == 2 and demos[0].observations.shape == (21, 3) and demos[0].actions.shape == (20, 1)
    with pytest.raises(ValueError, match="needs an env whose info has 'is_success'"):
        record_demos(model, env, n=1)
