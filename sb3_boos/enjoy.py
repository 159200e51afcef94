"""Playing a trained model, optionally into an MP4 video."""

from __future__ import annotations

from pathlib import Path

import cv2
import gymnasium as gym
import numpy as np

from sb3_boos.tdmpc.tdmpc import TDMPC_BOOS


def enjoy(env_id: str, model_path: str, episodes: int = 3, video: str | None = None, seed: int = 0) -> list[bool]:
    """Run ``episodes`` deterministic episodes; print and return their sticky success; write ``video`` if given."""
    if not Path(model_path).is_file():
        raise FileNotFoundError(f"No model at {model_path}.")
    env = gym.make(env_id, render_mode="rgb_array")
    model = TDMPC_BOOS.load(model_path, env=env)
    writer = None
    successes = []
    for episode in range(episodes):
        obs, _ = env.reset(seed=seed + episode)
        start, done, info = True, False, {}
        while not done:
            action, _ = model.predict(obs, episode_start=np.array([start]), deterministic=True)
            obs, _, terminated, truncated, info = env.step(action)
            start, done = False, terminated or truncated
            if video:
                frame = env.render()
                if writer is None:
                    Path(video).parent.mkdir(parents=True, exist_ok=True)
                    fps = env.metadata.get("render_fps", 25)
                    writer = cv2.VideoWriter(video, cv2.VideoWriter_fourcc(*"mp4v"), fps, frame.shape[1::-1])
                writer.write(np.ascontiguousarray(frame[:, :, ::-1]))
        successes.append(bool(info.get("is_success", False)))
        print(f"episode {episode}: success {successes[-1]}")
    if writer is not None:
        writer.release()
        print(f"wrote {video}")
    env.close()
    return successes
