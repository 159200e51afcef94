"""One training run as the CLI and the Figure 1 runner launch it: config, evaluation curve, checkpoints, resume.

A run lives in ``<log_folder>/<env>/<method>/seed_<n>/`` (or the folder ``--resume`` is given): ``config.json``
(everything needed to start it again), ``evaluations.csv`` and ``evaluations.npz`` (the success-rate curve),
``best_model.zip``, ``last_model.zip``, ``tensorboard/``, ``checkpoints/`` and, once finished, ``timing.json`` (its
wall time) and ``done``.

A resumed run is the run it continues, step for step on the CPU: checkpoints are taken between two agent steps (after
the updates of the last one) and only at an episode boundary, and every training episode resets with a seed drawn
from the run's seed and the episode's index (:class:`EpisodeSeeds`). The environment's state at a checkpoint is
therefore a function of one integer, saved with the model, its optimizers, the buffer and the RNG states, and no
env needs to be picklable.
"""

from __future__ import annotations

import errno
import json
import os
import shutil
import time
import warnings
from dataclasses import asdict, dataclass, field, fields
from functools import lru_cache
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch as th
from stable_baselines3.common.callbacks import BaseCallback, CallbackList, ProgressBarCallback
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.utils import get_device
from stable_baselines3.common.vec_env import DummyVecEnv

import sb3_boos  # noqa: F401  (registers the ids)
from sb3_boos.checkpoints import (
    LATEST,
    CheckpointError,
    DiskSpaceError,
    checkpoint_folders,
    find_checkpoint,
    load_checkpoint,
    read_checkpoint_state,
    remove_partial_writes,
    save_checkpoint,
    step_of,
    write_text_atomically,
)
from sb3_boos.evaluation import action_repeat_of, evaluate_episodes, evaluate_success, evaluation_seed
from sb3_boos.hyperparams_io import algorithm_kwargs, check_values, load_hyperparams, load_run_settings
from sb3_boos.run_folder import (
    DONE_FILE,
    EvaluationLog,
    EvaluationRow,
    RunLock,
    is_finished,
    read_evaluations,
    remove_temporary_files,
)
from sb3_boos.schedules import NoDemos
from sb3_boos.tdmpc.tdmpc import TDMPC_BOOS

__all__ = ["METHODS", "RunConfig", "evaluate_success", "make_config", "read_evaluations", "resume", "train"]

METHODS = ("boos", "tdmpc-ft", "bc", "tdmpc")
# MoDem's evaluation cadence: every 2,000 environment steps (1,000 agent steps at action repeat 2), 30 episodes.
EVAL_ENV_STEPS = 2000
N_EVAL_EPISODES = 30
CHECKPOINT_FREQ = 10_000
TIMING_FILE = "timing.json"  # a finished run's wall time (written just before ``done``)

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
# Settings a resumed run may change: they do not change what is computed.
RESUMABLE_CHANGES = ("log_folder", "folder", "device", "verbose", "progress_bar", "num_threads", "checkpoint_freq",
                     "keep_checkpoints", "track", "wandb_project", "eval_video")  # fmt: skip


@dataclass
class RunConfig:
    """Everything a run needs; saved as ``config.json`` so that ``--resume`` can rebuild it.

    :param env_id: the env id
    :param method: one of :data:`METHODS`
    :param seed: the run's seed
    :param log_folder: the runs' root folder (the run's folder is ``<log_folder>/<env>/<method>/seed_<n>``)
    :param hyperparams: the merged hyperparameter block
    :param eval_freq: agent steps between evaluations; None: every 2,000 environment steps (MoDem's cadence)
    :param n_eval_episodes: episodes per evaluation (sticky success)
    :param eval_batch: evaluation episodes planned as one batch; None: all of them on a GPU, one on a CPU
    :param n_envs: training envs stepped together (a checkpoint waits for an episode end in all of them, which the
        fixed-length episodes of the BOOS ids reach together)
    :param checkpoint_freq: agent steps between checkpoints (taken at the next episode boundary)
    :param device: torch device
    :param verbose: 0 or 1
    :param progress_bar: show a progress bar
    :param num_threads: torch threads of the run (None: torch's default)
    :param keep_checkpoints: keep the checkpoints once the run is done (they hold the replay buffer)
    :param folder: the run folder itself, overriding the one built from ``log_folder``
    :param track: log to Weights & Biases as well (``pip install "sb3-boos[track]"``; ``WANDB_MODE=offline`` works)
    :param wandb_project: the W&B project of tracked runs
    :param eval_video: every N evaluations, one evaluation episode as a video in TensorBoard (0: none)
    """

    env_id: str
    method: str = "boos"
    seed: int = 0
    log_folder: str = "logs"
    hyperparams: dict[str, Any] = field(default_factory=dict)
    eval_freq: int | None = None
    n_eval_episodes: int = N_EVAL_EPISODES
    eval_batch: int | None = None
    n_envs: int = 1
    checkpoint_freq: int = CHECKPOINT_FREQ
    device: str = "auto"
    verbose: int = 1
    progress_bar: bool = True
    num_threads: int | None = None
    keep_checkpoints: bool = False
    folder: str | None = None
    track: bool = False
    wandb_project: str = "sb3-boos"
    eval_video: int = 0

    @property
    def run_dir(self) -> Path:
        if self.folder is not None:
            return Path(self.folder)
        return Path(self.log_folder) / self.env_id.replace("/", "_") / self.method / f"seed_{self.seed}"

    @property
    def n_timesteps(self) -> int:
        return int(self.hyperparams.get("n_timesteps", 100_000))


# --- Building and checking a configuration ---------------------------------------------------------------------


@dataclass(frozen=True)
class EnvFacts:
    """What a run's configuration needs to know of its env."""

    observation_space: gym.Space
    action_space: gym.Space
    action_repeat: int
    frame_stack: int
    episode_length: int | None


@lru_cache(maxsize=32)
def _env_facts(env_id: str, env_kwargs_json: str) -> EnvFacts:
    try:
        env = gym.make(env_id, **json.loads(env_kwargs_json))
    except (TypeError, ValueError) as error:
        raise ValueError(f"env_kwargs {env_kwargs_json} do not make {env_id}: {error}") from None
    try:
        base = env.unwrapped
        return EnvFacts(env.observation_space, env.action_space, action_repeat_of(env), int(getattr(base, "frame_stack", 1)),
                        env.spec.max_episode_steps if env.spec is not None else None)  # fmt: skip
    finally:
        env.close()


def env_facts(env_id: str, env_kwargs: dict[str, Any] | None) -> EnvFacts:
    """Spaces, action repeat, frame stack and episode length of ``gym.make(env_id, **env_kwargs)`` (cached)."""
    return _env_facts(env_id, json.dumps(env_kwargs or {}, sort_keys=True))


def cpu_smoke_overrides(hyperparams: dict[str, Any], run_kwargs: dict[str, Any]) -> tuple[dict[str, Any], dict, list[str]]:
    """The hyperparameters and run settings of ``--cpu-smoke`` and one line per value it changes."""
    policy_kwargs = algorithm_kwargs({"policy_kwargs": hyperparams.get("policy_kwargs") or {}})["policy_kwargs"]
    changes = [f"{k}: {hyperparams.get(k)!r} -> {v!r}" for k, v in CPU_SMOKE.items() if hyperparams.get(k) != v]
    changes += [f"policy_kwargs {k}: {policy_kwargs.get(k)!r} -> {v!r}" for k, v in CPU_SMOKE_POLICY.items()
                if policy_kwargs.get(k) != v]  # fmt: skip
    changes += [f"{k}: -> {v!r}" for k, v in CPU_SMOKE_RUN.items() if k not in run_kwargs]
    hyperparams = {**hyperparams, **CPU_SMOKE, "policy_kwargs": {**policy_kwargs, **CPU_SMOKE_POLICY}}
    return hyperparams, {**CPU_SMOKE_RUN, **run_kwargs}, changes


def make_config(env_id: str, method: str = "boos", conf: str | None = None, overrides: dict[str, Any] | None = None,
                cpu_smoke: bool = False, announce: bool = False, env_kwargs: dict[str, Any] | None = None,
                **run_kwargs: Any) -> RunConfig:  # fmt: skip
    """A checked :class:`RunConfig`: every error a run could hit from its inputs is raised here, before training.

    :param env_id: the env id
    :param method: one of :data:`METHODS`
    :param conf: a hyperparameter YAML (default the shipped one)
    :param overrides: hyperparameters that replace the file's (``-params key:value``)
    :param cpu_smoke: tiny networks and budget
    :param announce: print the values ``--cpu-smoke`` overrides
    :param env_kwargs: env keywords merged into the file's ``env_kwargs`` (``--env-kwargs key:value``)
    :param run_kwargs: :class:`RunConfig` settings (they override the file's ``run`` block)
    """
    _check_env_id(env_id)
    hyperparams = load_hyperparams(env_id, conf)
    if cpu_smoke:
        hyperparams, run_kwargs, changes = cpu_smoke_overrides(hyperparams, run_kwargs)
        if announce and changes:
            print(f"--cpu-smoke overrides {'the file' if conf else 'the shipped'} values: " + "; ".join(changes))
    run_kwargs = {**load_run_settings(conf), **run_kwargs}
    hyperparams.update(overrides or {})
    if env_kwargs:
        file_kwargs = hyperparams.get("env_kwargs") or {}
        if not isinstance(file_kwargs, dict):
            raise ValueError(f"env_kwargs must be a mapping of env keywords, got {file_kwargs!r}.")
        hyperparams["env_kwargs"] = {**file_kwargs, **env_kwargs}
    unknown = sorted(set(run_kwargs) - {f.name for f in fields(RunConfig)})
    if unknown:
        raise TypeError(f"make_config takes no run setting(s) {unknown}.")
    run_kwargs["log_folder"] = str(Path(run_kwargs.get("log_folder", "logs")).resolve())  # resumable from anywhere
    config = check_config(RunConfig(env_id=env_id, method=method, hyperparams=hyperparams, **run_kwargs),
                          where=str(conf) if conf else "the hyperparameters")  # fmt: skip
    _check_writable(config.run_dir)
    return config


def _check_env_id(env_id: Any) -> None:
    if not isinstance(env_id, str) or env_id not in gym.registry:
        raise ValueError(
            f"Unknown env id {env_id!r}. Registered BOOS ids: {', '.join(i for i in gym.registry if i.startswith('BOOS/'))}."
        )


def check_config(config: RunConfig, where: str = "config") -> RunConfig:
    """``config`` with every value checked (env id, method, hyperparameters, run settings); eval_freq resolved."""
    _check_env_id(config.env_id)
    if config.method not in METHODS:
        raise ValueError(f"Unknown method {config.method!r}. Valid methods: {', '.join(METHODS)}.")
    if not isinstance(config.hyperparams, dict):
        raise ValueError(f"{where}: hyperparams must be a mapping, got {config.hyperparams!r}.")
    hyperparams = check_values(config.hyperparams, where)
    n_timesteps = int(hyperparams.get("n_timesteps", 100_000))
    learning_starts = hyperparams.get("learning_starts", 5000)
    if config.method != "bc" and learning_starts >= n_timesteps:
        raise ValueError(
            f"{where}: learning_starts ({learning_starts}) must be below n_timesteps ({n_timesteps}): the run would end "
            "before its first update."
        )
    if hyperparams.get("buffer_size", 1_000_000) <= hyperparams.get("horizon", 5):
        raise ValueError(f"{where}: buffer_size ({hyperparams['buffer_size']}) must exceed the horizon "
                         f"({hyperparams.get('horizon', 5)}) to hold one training window.")  # fmt: skip
    facts = env_facts(config.env_id, hyperparams.get("env_kwargs"))
    eval_freq = config.eval_freq if config.eval_freq is not None else max(EVAL_ENV_STEPS // facts.action_repeat, 1)
    for name, value, low in (("seed", config.seed, 0), ("eval_freq", eval_freq, 1),
                             ("n_eval_episodes", config.n_eval_episodes, 1), ("checkpoint_freq", config.checkpoint_freq, 1),
                             ("eval_batch", config.eval_batch, 1), ("num_threads", config.num_threads, 1),
                             ("n_envs", config.n_envs, 1),
                             ("verbose", config.verbose, 0)):  # fmt: skip
        if value is None and name in ("eval_batch", "num_threads"):
            continue
        if not isinstance(value, (int, np.integer)) or isinstance(value, bool) or value < low:
            raise ValueError(f"{where}: {name} must be an integer >= {low}, got {value!r}.")
    for name in ("progress_bar", "keep_checkpoints"):
        if not isinstance(getattr(config, name), bool):
            raise ValueError(f"{where}: {name} must be true or false, got {getattr(config, name)!r}.")
    return RunConfig(**{**asdict(config), "hyperparams": hyperparams, "eval_freq": int(eval_freq)})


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


# --- Disk -----------------------------------------------------------------------------------------------------------


def estimate_disk(config: RunConfig) -> dict[str, int]:
    """Bytes a run's checkpoint grows to, its saved models, and the most its folder holds at once.

    The buffer part counts one frame per transition for frame-stacked pixels (the buffer's compact storage) plus the
    extra frames of each episode start, and the observation twice for state vectors.
    """
    hyperparams = config.hyperparams
    facts = env_facts(config.env_id, hyperparams.get("env_kwargs"))
    transitions = min(int(hyperparams.get("buffer_size", 1_000_000)), config.n_timesteps)
    policy_kwargs = algorithm_kwargs({"policy_kwargs": hyperparams.get("policy_kwargs") or {}})["policy_kwargs"]
    model_bytes = _model_nbytes(config.env_id, json.dumps(hyperparams.get("env_kwargs") or {}, sort_keys=True),
                                json.dumps(policy_kwargs, sort_keys=True, default=str))  # fmt: skip
    spaces = (
        facts.observation_space.spaces.values()
        if isinstance(facts.observation_space, gym.spaces.Dict)
        else [facts.observation_space]
    )
    per_transition = 4 * int(np.prod(facts.action_space.shape)) + 16
    for space in spaces:
        if len(space.shape) == 3 and space.dtype == np.uint8:
            frames = 1 + (facts.frame_stack - 1) / (facts.episode_length or 100)
            per_transition += int(np.prod(space.shape) // facts.frame_stack * frames)
        else:
            per_transition += 2 * int(np.prod(space.shape)) * space.dtype.itemsize
    checkpoint = model_bytes + transitions * per_transition + 16 * 2**20
    models = 2 * model_bytes  # best_model.zip and last_model.zip
    return {"checkpoint": int(checkpoint), "models": int(models), "peak": int(2 * checkpoint + models)}


@lru_cache(maxsize=32)
def _model_nbytes(env_id: str, env_kwargs_json: str, policy_kwargs_json: str) -> int:
    """Bytes of a policy's weights (model and target) and of Adam's two moments of the trained ones."""
    from sb3_boos.tdmpc.policies import TDMPCPolicy

    facts = _env_facts(env_id, env_kwargs_json)
    policy = TDMPCPolicy(facts.observation_space, facts.action_space, lambda _: 1e-3, **json.loads(policy_kwargs_json))
    weights = sum(p.numel() * p.element_size() for p in policy.parameters())
    model_params = sum(p.numel() * p.element_size() for p in policy.model.parameters())
    pi_params = sum(p.numel() * p.element_size() for p in policy.model.policy.parameters())
    return int(weights + 2 * model_params + 2 * pi_params)


def format_bytes(n: float) -> str:
    """``1536`` -> ``"1.5 KB"`` (powers of 1024)."""
    for unit in ("bytes", "KB", "MB", "GB", "TB"):
        if abs(n) < 1024 or unit == "TB":
            return f"{n:.0f} {unit}" if unit == "bytes" else f"{n:.1f} {unit}"
        n /= 1024
    return f"{n:.1f} TB"


def describe_disk(config: RunConfig) -> str:
    """One line: the disk the run needs and the disk free where it writes."""
    estimate = estimate_disk(config)
    folder = config.run_dir if config.run_dir.exists() else Path(config.log_folder)
    while not folder.exists():
        folder = folder.parent
    free = shutil.disk_usage(folder).free
    return (f"disk: checkpoints of this run grow to {format_bytes(estimate['checkpoint'])}; its folder holds up to "
            f"{format_bytes(estimate['peak'])} at once (2 checkpoints and the saved models); {format_bytes(free)} free "
            f"on {folder}")  # fmt: skip


# --- The training env -------------------------------------------------------------------------------------------


def episode_seed(seed: int, episode: int, env_index: int = 0) -> int:
    """Reset seed of training episode ``episode`` of env ``env_index`` of a run with seed ``seed``."""
    entropy = [seed, episode] if env_index == 0 else [seed, episode, env_index]
    return int(np.random.SeedSequence(entropy).generate_state(1)[0])


class EpisodeSeeds(gym.Wrapper):
    """Reset every training episode with a seed drawn from the run's seed and the episode's index.

    The env's state at an episode boundary is then a function of ``episodes`` alone, which a checkpoint saves. A seed
    passed to ``reset`` (SB3 passes the model's seed to the first one) is replaced by the episode's own.

    :param env: the env
    :param seed: the run's seed
    :param env_index: the env's index among the run's training envs
    """

    def __init__(self, env: gym.Env, seed: int, env_index: int = 0) -> None:
        super().__init__(env)
        self.run_seed, self.env_index = seed, env_index
        self.episodes = 0  # resets done so far; the current episode is episodes - 1

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[Any, dict[str, Any]]:
        episode = self.episodes
        self.episodes += 1
        return self.env.reset(seed=episode_seed(self.run_seed, episode, self.env_index), options=options)


def make_training_env(config: RunConfig) -> tuple[DummyVecEnv, list[EpisodeSeeds]]:
    """The run's ``n_envs`` training envs (each monitored, each with its :class:`EpisodeSeeds`) as one VecEnv."""
    seeded = [EpisodeSeeds(make_env(config), config.seed, i) for i in range(config.n_envs)]
    return DummyVecEnv([lambda env=env: Monitor(env) for env in seeded]), seeded


def default_eval_batch(config: RunConfig) -> int:
    """Evaluation episodes planned at once by default: all of them on a GPU, one at a time on a CPU.

    Planning is compute-bound on a CPU: measured on 2 cores, a batch of 6 pixel envs (TD-MPC's networks, 537
    trajectories each) took 1.12 s per env and step against 0.92 s planned one at a time, while a GPU plans a batch of
    30 envs in about the time of one.
    """
    return config.n_eval_episodes if get_device(config.device).type == "cuda" else 1


def make_env(config: RunConfig) -> gym.Env:
    """The run's env, with its ``env_kwargs``."""
    return gym.make(config.env_id, **(config.hyperparams.get("env_kwargs") or {}))


# --- The run ----------------------------------------------------------------------------------------------------


def _config_record(config: RunConfig) -> dict[str, Any]:
    record = {k: v for k, v in asdict(config).items() if k not in RESUMABLE_CHANGES}
    return json.loads(json.dumps(record, default=str))  # tuples as lists, as in config.json


def _differences(saved: Any, current: Any, prefix: str = "") -> list[str]:
    if isinstance(saved, dict) and isinstance(current, dict):
        found = []
        for key in sorted(set(saved) | set(current), key=str):
            found += _differences(saved.get(key, "<unset>"), current.get(key, "<unset>"), f"{prefix}{key}.")
        return found
    return [] if saved == current else [f"{prefix[:-1]}: {saved!r} -> {current!r}"]


class _Run:
    """The evaluation and checkpoint schedule of a run, acted on between two agent steps."""

    def __init__(self, config: RunConfig, log: EvaluationLog, eval_envs: list[gym.Env], seeds: list[EpisodeSeeds],
                 state: dict[str, Any] | None) -> None:  # fmt: skip
        self.config, self.log, self.eval_envs, self.seeds = config, log, eval_envs, seeds
        state = state or {}
        self.best_success = float(state.get("best_success", -1.0))
        self.next_eval = int(state.get("next_eval", 0))  # a fresh run is evaluated at step 0, right after BC
        self.next_checkpoint = int(state.get("next_checkpoint", 0))
        self.video: Any = None  # an EvalVideoCallback, with --eval-video

    def at_clean_point(self, model: TDMPC_BOOS, final: bool) -> None:
        """Evaluate and checkpoint as due; called after the updates of an agent step and before the next one."""
        t = model.num_timesteps
        last = self.log.rows[-1].timesteps if self.log.rows else -1
        if last < t and (t >= self.next_eval or final):
            self.evaluate(model)
            self.next_eval = (t // self.config.eval_freq + 1) * self.config.eval_freq
        # Only at an episode boundary: the env's state is then its episode index (EpisodeSeeds).
        if not final and t >= self.next_checkpoint and bool(np.all(model._last_episode_starts)):
            self.next_checkpoint = (t // self.config.checkpoint_freq + 1) * self.config.checkpoint_freq
            extra = {"best_success": self.best_success, "next_eval": self.next_eval,
                     "next_checkpoint": self.next_checkpoint, "episodes": [s.episodes - 1 for s in self.seeds],
                     "config": _config_record(self.config)}  # fmt: skip
            save_checkpoint(model, self.config.run_dir / "checkpoints", extra)

    def evaluate(self, model: TDMPC_BOOS) -> EvaluationRow:
        row = evaluate_episodes(model, self.eval_envs, self.config.n_eval_episodes, self.config.seed, model.num_timesteps)
        self.log.append(row)
        model.logger.record("eval/success_rate", row.success_rate)
        model.logger.record("eval/mean_return", row.mean_return)
        if self.video is not None:  # its episode plans too: the training env's warm start is kept around it
            plan_state = model.policy.get_plan_state()
            try:
                self.video.on_evaluation(model)
            finally:
                model.policy.set_plan_state(plan_state)
        if row.success_rate > self.best_success:
            self.best_success = row.success_rate
            _save_model_atomically(model, self.config.run_dir / "best_model.zip")
        return row


class _RunCallback(BaseCallback):
    def __init__(self, run: _Run) -> None:
        super().__init__()
        self.run = run

    def _on_rollout_start(self) -> None:  # SB3 calls it after the previous step's updates
        self.run.at_clean_point(self.model, final=False)

    def _on_step(self) -> bool:
        return True

    def _on_training_end(self) -> None:
        self.run.at_clean_point(self.model, final=True)


def _save_model_atomically(model: TDMPC_BOOS, path: Path) -> None:
    temporary = path.with_name(path.name + ".partial")
    try:
        model.save(temporary)
        os.replace(temporary, path)
    except BaseException:
        temporary.unlink(missing_ok=True)
        raise


def train(config: RunConfig) -> Path:
    """Run (or finish) one training run; returns its folder. A run with a checkpoint continues from it.

    Raises ``RunLockedError`` when another process trains in the folder, ``CheckpointError`` when the folder has
    evaluations or checkpoints but none of them can be resumed (the folder is then left as it was), ``ValueError``
    when the configuration differs from the one the checkpoint was trained with, and ``DiskSpaceError`` when a
    checkpoint does not fit on the disk.
    """
    run_dir = config.run_dir
    run_dir.mkdir(parents=True, exist_ok=True)
    with RunLock(run_dir):
        try:
            return _train_locked(config)
        except DiskSpaceError:
            raise
        except OSError as error:  # e.g. an evaluation log or a model written to a full disk
            if error.errno not in (errno.ENOSPC, errno.EDQUOT):
                raise
            free = shutil.disk_usage(run_dir).free
            raise DiskSpaceError(
                error.errno,
                f"The disk of {run_dir} is full ({error.strerror}: {error.filename}); {free:,} bytes are free. Nothing "
                "half-written was kept; free some space and resume the run.",
            ) from error


def _train_locked(config: RunConfig) -> Path:
    run_dir = config.run_dir
    if is_finished(run_dir):
        steps = str(read_done(run_dir)["num_timesteps"])
        if config.verbose:
            extended = "" if steps == str(config.n_timesteps) or config.method == "bc" else (
                f"; n_timesteps={config.n_timesteps} is not applied: a finished run is not extended, start a new run "
                "folder to train longer"
            )  # fmt: skip
            print(f"{run_dir} is already finished at {steps} agent steps{extended}")
        return run_dir
    folder = run_dir / "checkpoints"
    checkpoint, problems = find_checkpoint(folder)
    log = EvaluationLog(run_dir)
    state = None
    if checkpoint is None:
        trained = [row.timesteps for row in log.rows if row.timesteps > 0]
        if problems or trained:
            raise CheckpointError(
                f"{run_dir} has {'evaluations up to step ' + str(max(trained)) if trained else 'checkpoints'} but no "
                "usable checkpoint, so it cannot be resumed; it was left as it is. "
                + " ".join(f"({p})" for p in problems)
                + " Move the folder away (or restore a checkpoint) to train this run again."
            )
    else:
        state = read_checkpoint_state(checkpoint)
        changed = _differences(state.get("config", {}), _config_record(config))
        if changed:
            raise ValueError(
                f"The settings of {run_dir} differ from those its checkpoint {checkpoint.name} was trained with, which "
                f"it cannot honour: {'; '.join(changed)}. Restore config.json or start a new run folder."
            )
    for problem in problems:
        warnings.warn(f"Skipping an unusable checkpoint: {problem}.", stacklevel=2)
        if config.verbose:
            print(f"warning: skipping an unusable checkpoint: {problem}")
    # From here on the folder changes: left-overs of interrupted writes go, newer unusable checkpoints too.
    remove_temporary_files(run_dir)
    remove_partial_writes(folder)
    if checkpoint is not None:
        for newer in checkpoint_folders(folder):
            if step_of(newer) > step_of(checkpoint):
                shutil.rmtree(newer)
        if (folder / LATEST).exists() and (folder / LATEST).read_text(errors="replace").strip() != checkpoint.name:
            write_text_atomically(folder / LATEST, checkpoint.name)
    else:
        write_text_atomically(run_dir / "config.json", json.dumps(asdict(config), indent=2, default=str))
    if config.verbose:
        print(describe_disk(config))
    threads = th.get_num_threads()
    if config.num_threads:
        th.set_num_threads(config.num_threads)
    try:
        return _build_and_run(config, checkpoint, log)
    finally:
        th.set_num_threads(threads)  # train() in a notebook or a test leaves the caller's setting alone


def _build_and_run(config: RunConfig, checkpoint: Path | None, log: EvaluationLog) -> Path:
    run_dir, folder, done = config.run_dir, config.run_dir / "checkpoints", config.run_dir / DONE_FILE
    started = time.monotonic()
    state = None
    env, seeds = make_training_env(config)
    n_eval_envs = min(config.eval_batch or default_eval_batch(config), config.n_eval_episodes)
    eval_envs = [make_env(config) for _ in range(n_eval_envs)]
    tracking = video = None
    try:
        if config.track:
            from sb3_boos.tracking import start_tracking

            tracking = start_tracking(run_dir, asdict(config), project=config.wandb_project, group=config.env_id,
                                      name=f"{config.method}-seed{config.seed}")  # fmt: skip
        if checkpoint is not None:
            model, state = load_checkpoint(checkpoint, TDMPC_BOOS, env, device=config.device,
                                           tensorboard_log=str(run_dir / "tensorboard"))  # fmt: skip
            for wrapper, episode in zip(seeds, state["episodes"]):
                wrapper.episodes = int(episode)  # the next reset replays the checkpoint's episode start
            log.truncate(model.num_timesteps)  # rows after the checkpoint are evaluated again
            if config.verbose:
                print(f"resuming {run_dir} from {checkpoint.name} ({model.num_timesteps} steps)")
        else:
            log.truncate(-1)
            kwargs = method_kwargs(config.method, config.hyperparams)
            policy = config.hyperparams.get("policy", "CnnPolicy")
            model = TDMPC_BOOS(policy, env, seed=config.seed, device=config.device, verbose=config.verbose,
                               tensorboard_log=str(run_dir / "tensorboard"), **kwargs)  # fmt: skip
        run = _Run(config, log, eval_envs, seeds, state)
        if config.eval_video:
            from sb3_boos.video import EvalVideoCallback

            env_kwargs = config.hyperparams.get("env_kwargs") or {}
            video_env = gym.make(config.env_id, render_mode="rgb_array", **env_kwargs)
            video = run.video = EvalVideoCallback(video_env, every=config.eval_video, seed=evaluation_seed(config.seed, 0))
        if config.method == "bc":  # the paper's BC-only configuration: no RL, one evaluation of the cloned policy
            if not model.bc_done:
                model.pretrain_bc()
            if not log.rows:
                run.evaluate(model)
        else:
            _learn(model, config, run, fresh=checkpoint is None)
        _save_model_atomically(model, run_dir / "last_model.zip")
        summary = {"num_timesteps": int(model.num_timesteps), "n_updates": int(model._n_updates),
                   "n_sampled": int(getattr(model.replay_buffer, "n_sampled", 0) or 0)}  # fmt: skip
        # What the run cost, for figure1's time estimates; only an unresumed run's time is the whole run's.
        timing = {"wall_seconds": round(time.monotonic() - started, 1), "resumed": checkpoint is not None,
                  "num_threads": config.num_threads or th.get_num_threads()}  # fmt: skip
        write_text_atomically(run_dir / TIMING_FILE, json.dumps(timing))
        write_text_atomically(done, json.dumps(summary))
        if not config.keep_checkpoints:
            shutil.rmtree(folder, ignore_errors=True)
    finally:
        env.close()
        for eval_env in eval_envs:
            eval_env.close()
        if video is not None:
            video.env.close()
        if tracking is not None:
            tracking.finish()
    return run_dir


def _learn(model: TDMPC_BOOS, config: RunConfig, run: _Run, fresh: bool) -> None:
    callbacks: list[BaseCallback] = [_RunCallback(run)]
    # Our own progress bar, closed on any exit: one left open prints an ImportError at interpreter shutdown.
    if config.track:
        from sb3_boos.tracking import tracking_callback

        callbacks.append(tracking_callback(model_save_path=config.run_dir / "wandb"))
    bar = ProgressBarCallback() if config.progress_bar else None
    if bar is not None:
        callbacks.append(bar)
    try:
        model.learn(max(config.n_timesteps - model.num_timesteps, 0), callback=CallbackList(callbacks),
                    reset_num_timesteps=fresh, progress_bar=False, tb_log_name=config.method)  # fmt: skip
    finally:
        if bar is not None and getattr(bar, "pbar", None) is not None:
            bar.pbar.close()


def read_done(run_dir: str | Path) -> dict[str, int]:
    """The ``done`` file of a finished run: ``num_timesteps``, ``n_updates`` and ``n_sampled`` (an older plain step
    count gives ``num_timesteps`` only)."""
    text = (Path(run_dir) / DONE_FILE).read_text().strip()
    try:
        data = json.loads(text)
    except json.JSONDecodeError:
        raise ValueError(f"{Path(run_dir) / DONE_FILE} holds {text[:40]!r}, not a run summary.") from None
    return data if isinstance(data, dict) else {"num_timesteps": int(data)}


def resume(run_dir: str | Path, **overrides: Any) -> Path:
    """Continue the run saved in ``run_dir`` itself (its ``config.json``, checked as ``train`` inputs are).

    :param run_dir: the run folder (wherever it was moved or copied to)
    :param overrides: settings that do not change what is computed: ``device``, ``verbose``, ``progress_bar``,
        ``num_threads``, ``checkpoint_freq``, ``keep_checkpoints``
    """
    run_dir = Path(run_dir).resolve()
    path = run_dir / "config.json"
    if not path.is_file():
        raise FileNotFoundError(f"{run_dir} holds no config.json: it is not a run folder of `python -m sb3_boos train`.")
    try:
        data = json.loads(path.read_text())
    except (UnicodeDecodeError, json.JSONDecodeError) as error:
        raise ValueError(f"{path} is not valid JSON ({error}).") from None
    if not isinstance(data, dict):
        raise ValueError(f"{path} must hold a JSON object of run settings.")
    not_allowed = sorted(set(overrides) - set(RESUMABLE_CHANGES))
    if not_allowed:
        raise ValueError(f"A resumed run cannot change {not_allowed}; it may change {', '.join(RESUMABLE_CHANGES)}.")
    valid = {f.name for f in fields(RunConfig)}
    unknown = sorted(set(data) - valid)
    if unknown or "env_id" not in data:
        raise ValueError(f"{path}: unknown setting(s) {unknown} or no env_id. Valid settings: {', '.join(sorted(valid))}.")
    data.update(overrides, folder=str(run_dir))
    return train(check_config(RunConfig(**data), where=str(path)))
