"""Atomic training checkpoints: model with optimizers, replay buffer (with ``n_sampled``) and RNG states.

A checkpoint is written into a temporary folder, then renamed, then named in ``latest`` (itself replaced
atomically), so that a run killed at any moment leaves the previous checkpoint intact and readable.
"""

from __future__ import annotations

import json
import os
import random
import shutil
from pathlib import Path
from typing import Any

import numpy as np
import torch as th

LATEST = "latest"


def _write_text_atomically(path: Path, text: str) -> None:
    temporary = path.with_name(path.name + ".tmp")
    with open(temporary, "w") as file:
        file.write(text)
        file.flush()
        os.fsync(file.fileno())
    os.replace(temporary, path)


def rng_state(model: Any) -> dict[str, Any]:
    """Python, numpy, torch and planner random states."""
    generator = getattr(model.policy, "_explore_generator", None)
    return {
        "python": random.getstate(),
        "numpy": np.random.get_state(),
        "torch": th.get_rng_state(),
        "cuda": th.cuda.get_rng_state_all() if th.cuda.is_available() else None,
        "planner": generator.get_state() if generator is not None else None,
    }


def restore_rng_state(model: Any, state: dict[str, Any]) -> None:
    """Undo :func:`rng_state`."""
    random.setstate(state["python"])
    np.random.set_state(state["numpy"])
    th.set_rng_state(state["torch"])
    if state["cuda"] is not None and th.cuda.is_available():
        th.cuda.set_rng_state_all(state["cuda"])
    if state["planner"] is not None:
        model.policy._generator(False).set_state(state["planner"])


def save_checkpoint(model: Any, folder: Path, extra: dict[str, Any], keep: int = 2) -> Path:
    """Write ``folder/step_<num_timesteps>`` and point ``folder/latest`` at it; keep the newest ``keep``."""
    folder.mkdir(parents=True, exist_ok=True)
    name = f"step_{model.num_timesteps:09d}"
    temporary = folder / f".{name}.partial"
    shutil.rmtree(temporary, ignore_errors=True)
    temporary.mkdir()
    model.save(temporary / "model.zip")
    model.save_replay_buffer(temporary / "replay_buffer.pkl")
    th.save(rng_state(model), temporary / "rng.pt")
    (temporary / "state.json").write_text(json.dumps({"num_timesteps": model.num_timesteps, **extra}))
    final = folder / name
    shutil.rmtree(final, ignore_errors=True)
    os.replace(temporary, final)
    _write_text_atomically(folder / LATEST, name)
    for old in sorted(p for p in folder.glob("step_*") if p.is_dir())[:-keep]:
        shutil.rmtree(old, ignore_errors=True)
    return final


def latest_checkpoint(folder: Path) -> Path | None:
    """The checkpoint ``latest`` names, or None when there is none."""
    pointer = folder / LATEST
    if not pointer.is_file():
        return None
    path = folder / pointer.read_text().strip()
    return path if (path / "state.json").is_file() else None


def load_checkpoint(path: Path, algorithm: type, env: Any, **kwargs: Any) -> tuple[Any, dict[str, Any]]:
    """The model of a checkpoint with its buffer and RNG states restored, and the extra state saved with it."""
    model = algorithm.load(path / "model.zip", env=env, **kwargs)
    model.load_replay_buffer(path / "replay_buffer.pkl")
    restore_rng_state(model, th.load(path / "rng.pt", weights_only=False))
    return model, json.loads((path / "state.json").read_text())
