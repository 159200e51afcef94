"""One training run as the CLI and the Figure 1 runner launch it: config, evaluation curve, checkpoints, resume.

A run lives in ``<log_folder>/<env>/<method>/seed_<n>/``: ``config.json`` (everything needed to start it again),
``evaluations.csv`` (the success-rate curve), ``best_model.zip``, ``last_model.zip``, ``tensorboard/``,
``checkpoints/`` and, once finished, ``done``.
"""

from __future__ import annotations

import csv
import json
import os
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.callbacks import BaseCallback, CallbackList

import sb3_boos  # noqa: F401  (registers the ids)
from sb3_boos.checkpoints import latest_checkpoint, load_checkpoint, save_checkpoint
from sb3_boos.hyperparams_io import algorithm_kwargs, check_keys, load_hyperparams
from sb3_boos.schedules import NoDemos
from sb3_boos.tdmpc.tdmpc import TDMPC_BOOS

METHODS = ("boos", "tdmpc-ft", "bc", "tdmpc")
CSV_FIELDS = ("timesteps", "success_rate", "mean_return", "n_episodes")

# Tiny networks and budget: the whole pipeline in minutes on 2 CPU cores (not a result).
CPU_SMOKE = {
    "n_timesteps": 1000,
    "learning_starts": 300,
    "batch_size": 32,
    "buffer_size": 10_000,
    "horizon": 3,
    "bc_steps": 50,
}
CPU_SMOKE_POLICY = {"latent_dim": 16, "mlp_dim": 64, "enc_dim": 64, "num_samples": 64, "num_elites": 8, "iterations": 2}
CPU_SMOKE_RUN = {"eval_freq": 500, "n_eval_episodes": 3, "checkpoint_freq": 500}


@dataclass
class RunConfig:
    """Everything a run needs; saved as ``config.json`` so that ``--resume`` can rebuild it."""

    env_id: str
    method: str = "boos"
    seed: int = 0
    log_folder: str = "logs"
    hyperparams: dict[str, Any] = field(default_factory=dict)
    eval_freq: int = 10_000
    n_eval_episodes: int = 30
    checkpoint_freq: int = 10_000
    device: str = "auto"
    verbose: int = 1
    progress_bar: bool = True

    @property
    def run_dir(self) -> Path:
        return Path(self.log_folder) / self.env_id.replace("/", "_") / self.method / f"seed_{self.seed}"

    @property
    def n_timesteps(self) -> int:
        return int(self.hyperparams.get("n_timesteps", 100_000))


def make_config(env_id: str, method: str = "boos", conf: str | None = None, overrides: dict[str, Any] | None = None,
                cpu_smoke: bool = False, **run_kwargs: Any) -> RunConfig:  # fmt: skip
    """A checked :class:`RunConfig`: every error a run could hit from its inputs is raised here, before training."""
    if env_id not in gym.registry:
        raise ValueError(
            f"Unknown env id {env_id!r}. Registered BOOS ids: {', '.join(i for i in gym.registry if i.startswith('BOOS/'))}."
        )
    if method not in METHODS:
        raise ValueError(f"Unknown method {method!r}. Valid methods: {', '.join(METHODS)}.")
    hyperparams = load_hyperparams(env_id, conf)
    if cpu_smoke:
        policy_kwargs = algorithm_kwargs({"policy_kwargs": hyperparams.get("policy_kwargs") or {}})["policy_kwargs"]
        hyperparams.update(CPU_SMOKE, policy_kwargs={**policy_kwargs, **CPU_SMOKE_POLICY})
        run_kwargs = {**CPU_SMOKE_RUN, **run_kwargs}
    hyperparams.update(overrides or {})
    check_keys(hyperparams, "the overrides")
    run_kwargs["log_folder"] = str(Path(run_kwargs.get("log_folder", "logs")).resolve())  # resumable from anywhere
    config = RunConfig(env_id=env_id, method=method, hyperparams=hyperparams, **run_kwargs)
    _check_writable(config.run_dir)
    return config


def _check_writable(folder: Path) -> None:
    try:
        folder.mkdir(parents=True, exist_ok=True)
        probe = folder / ".write-test"
        probe.write_text("ok")
        probe.unlink()
    except OSError as error:
        raise ValueError(f"The log folder {folder} is not writable ({error}).") from None


def method_kwargs(method: str, hyperparams: dict[str, Any]) -> dict[str, Any]:
    """Constructor keywords of one of the paper's configurations (Fig. 1) on top of the file's."""
    kwargs = algorithm_kwargs(hyperparams)
    if method == "tdmpc":
        kwargs["demos"] = None
        kwargs.pop("offline_schedule", None)
    elif method == "tdmpc-ft":
        kwargs["offline_schedule"] = NoDemos()
    elif method == "bc":
        kwargs["policy_kwargs"] = {**kwargs.get("policy_kwargs", {}), "act_with": "prior"}
    return kwargs


def make_env(config: RunConfig) -> gym.Env:
    """The run's env, with its ``env_kwargs``."""
    return gym.make(config.env_id, **(config.hyperparams.get("env_kwargs") or {}))


class SuccessEvaluation(BaseCallback):
    """Every ``eval_freq`` steps: ``n_episodes`` deterministic episodes, success if ``is_success`` at their end.

    Appends a row to ``evaluations.csv`` (flushed to disk at once) and saves ``best_model.zip`` on a new best.
    """

    def __init__(self, env: gym.Env, config: RunConfig, best_success: float = -1.0) -> None:
        super().__init__()
        self.env, self.config = env, config
        self.best_success = best_success
        self.csv_path = config.run_dir / "evaluations.csv"
        self._next_eval = 0

    def _on_training_start(self) -> None:
        self._next_eval = (self.num_timesteps // self.config.eval_freq + 1) * self.config.eval_freq

    def _on_step(self) -> bool:
        if self.num_timesteps >= self._next_eval:
            self._next_eval += self.config.eval_freq
            self.evaluate()
        return True

    def evaluate(self) -> float:
        success, mean_return = evaluate_success(self.model, self.env, self.config.n_eval_episodes, self.config.seed)
        append_evaluation(self.csv_path, self.num_timesteps, success, mean_return, self.config.n_eval_episodes)
        self.logger.record("eval/success_rate", success)
        self.logger.record("eval/mean_return", mean_return)
        if success > self.best_success:
            self.best_success = success
            self.model.save(self.config.run_dir / "best_model.zip")
        return success


def evaluate_success(model: TDMPC_BOOS, env: gym.Env, n_episodes: int, seed: int) -> tuple[float, float]:
    """Sticky success rate and mean return of deterministic episodes from fixed evaluation seeds."""
    successes, returns = [], []
    for episode in range(n_episodes):
        obs, _ = env.reset(seed=10_000 * (seed + 1) + episode)
        start, done, total = True, False, 0.0
        info: dict[str, Any] = {}
        while not done:
            action, _ = model.predict(obs, episode_start=np.array([start]), deterministic=True)
            obs, reward, terminated, truncated, info = env.step(action)
            start, done, total = False, terminated or truncated, total + float(reward)
        successes.append(bool(info.get("is_success", False)))
        returns.append(total)
    return float(np.mean(successes)), float(np.mean(returns))


def append_evaluation(path: Path, timesteps: int, success: float, mean_return: float, n_episodes: int) -> None:
    """Append one row (with a header for a new file), flushed and synced so that a kill loses no written row."""
    new = not path.is_file()
    with open(path, "a", newline="") as file:
        writer = csv.writer(file)
        if new:
            writer.writerow(CSV_FIELDS)
        writer.writerow([timesteps, f"{success:.6f}", f"{mean_return:.6f}", n_episodes])
        file.flush()
        os.fsync(file.fileno())


def read_evaluations(path: Path) -> list[dict[str, float]]:
    """The rows of an ``evaluations.csv``."""
    with open(path, newline="") as file:
        return [{k: float(v) for k, v in row.items()} for row in csv.DictReader(file)]


def _truncate_evaluations(path: Path, timesteps: int) -> None:
    # Rows written after the checkpoint we resume from are evaluated again: drop them so the curve has no duplicates.
    if not path.is_file():
        return
    rows = [row for row in read_evaluations(path) if row["timesteps"] <= timesteps]
    temporary = path.with_name(path.name + ".tmp")
    with open(temporary, "w", newline="") as file:
        writer = csv.writer(file)
        writer.writerow(CSV_FIELDS)
        for row in rows:
            writer.writerow([int(row["timesteps"]), f"{row['success_rate']:.6f}", f"{row['mean_return']:.6f}",
                             int(row["n_episodes"])])  # fmt: skip
    os.replace(temporary, path)


class PeriodicCheckpoint(BaseCallback):
    """Every ``every`` steps, an atomic checkpoint (model, optimizers, buffer, RNG, best evaluation so far)."""

    def __init__(self, folder: Path, every: int, evaluation: SuccessEvaluation) -> None:
        super().__init__()
        self.folder, self.every, self.evaluation = folder, every, evaluation
        self._next = 0

    def _on_training_start(self) -> None:
        self._next = (self.num_timesteps // self.every + 1) * self.every

    def _on_step(self) -> bool:
        if self.num_timesteps >= self._next:
            self._next += self.every
            save_checkpoint(self.model, self.folder, {"best_success": self.evaluation.best_success})
        return True


def train(config: RunConfig) -> Path:
    """Run (or finish) one training run; returns its folder. A run with a checkpoint continues from it."""
    run_dir = config.run_dir
    run_dir.mkdir(parents=True, exist_ok=True)
    if (run_dir / "done").is_file():
        return run_dir
    (run_dir / "config.json").write_text(json.dumps(asdict(config), indent=2, default=str))
    env, eval_env = make_env(config), make_env(config)
    checkpoint = latest_checkpoint(run_dir / "checkpoints")
    if checkpoint is not None:
        model, state = load_checkpoint(checkpoint, TDMPC_BOOS, env, device=config.device,
                                       tensorboard_log=str(run_dir / "tensorboard"))  # fmt: skip
        _truncate_evaluations(run_dir / "evaluations.csv", model.num_timesteps)
        best = float(state.get("best_success", -1.0))
        if config.verbose:
            print(f"resuming {run_dir} from {checkpoint.name} ({model.num_timesteps} steps)")
    else:
        kwargs = method_kwargs(config.method, config.hyperparams)
        policy = config.hyperparams.get("policy", "CnnPolicy")
        model = TDMPC_BOOS(policy, env, seed=config.seed, device=config.device, verbose=config.verbose,
                           tensorboard_log=str(run_dir / "tensorboard"), **kwargs)  # fmt: skip
        best = -1.0
    evaluation = SuccessEvaluation(eval_env, config, best)
    if config.method == "bc":  # the paper's BC-only configuration: no RL, one evaluation of the cloned policy
        if not model.bc_done:
            model.pretrain_bc()
        evaluation.init_callback(model)
        evaluation.evaluate()
    else:
        remaining = config.n_timesteps - model.num_timesteps
        if remaining > 0:
            callbacks = CallbackList(
                [evaluation, PeriodicCheckpoint(run_dir / "checkpoints", config.checkpoint_freq, evaluation)]
            )
            model.learn(remaining, callback=callbacks, reset_num_timesteps=checkpoint is None,
                        progress_bar=config.progress_bar, tb_log_name=config.method)  # fmt: skip
        if not (run_dir / "evaluations.csv").is_file():
            evaluation.init_callback(model)
            evaluation.evaluate()
    model.save(run_dir / "last_model.zip")
    (run_dir / "done").write_text(str(model.num_timesteps))
    env.close()
    eval_env.close()
    return run_dir


def resume(run_dir: str | Path, **overrides: Any) -> Path:
    """Continue the run saved in ``run_dir`` (its ``config.json``) from its latest checkpoint."""
    path = Path(run_dir) / "config.json"
    if not path.is_file():
        raise FileNotFoundError(f"{run_dir} holds no config.json: it is not a run folder of `python -m sb3_boos train`.")
    data = json.loads(path.read_text())
    data.update(overrides)
    return train(RunConfig(**data))
