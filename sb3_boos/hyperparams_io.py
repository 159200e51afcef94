"""Reading rl-zoo-style hyperparameter files for TDMPC_BOOS and checking every key and value before training starts.

Values are checked for type and range against :data:`RANGES` and, for keys without an entry there, against the type
annotation of the ``TDMPC_BOOS`` (or ``TDMPCPolicy``) argument, so that a new constructor argument is checked too.
"""

from __future__ import annotations

import inspect
import math
from importlib import resources
from pathlib import Path
from typing import Any

import yaml

from sb3_boos.tdmpc.policies import TDMPCPolicy
from sb3_boos.tdmpc.tdmpc import TDMPC_BOOS

# Keys of the zoo format that are not constructor arguments.
ZOO_KEYS = ("n_timesteps", "policy", "env_kwargs")
_NOT_FROM_FILES = ("self", "policy", "env", "_init_setup_model", "verbose", "device", "seed", "tensorboard_log")
ALGORITHM_KEYS = tuple(k for k in inspect.signature(TDMPC_BOOS.__init__).parameters if k not in _NOT_FROM_FILES)
_POLICY_NOT_FROM_FILES = ("self", "observation_space", "action_space", "lr_schedule", "optimizer_class")
POLICY_KEYS = tuple(k for k in inspect.signature(TDMPCPolicy.__init__).parameters if k not in _POLICY_NOT_FROM_FILES)

# (kind, low, high, low_inclusive): the valid values of numeric keys; None is no bound.
RANGES: dict[str, tuple[str, float | None, float | None, bool]] = {
    "n_timesteps": ("int", 1, None, True),
    "learning_starts": ("int", 0, None, True),
    "seed_updates": ("int", 0, None, True),
    "batch_size": ("int", 1, None, True),
    "buffer_size": ("int", 1, None, True),
    "learning_rate": ("float", 0, None, False),
    "bc_learning_rate": ("float", 0, None, False),
    "gamma": ("float", 0, 1, False),
    "tau": ("float", 0, 1, False),
    "rho": ("float", 0, 1, False),
    "horizon": ("int", 1, None, True),
    "consistency_coef": ("float", 0, None, True),
    "reward_coef": ("float", 0, None, True),
    "value_coef": ("float", 0, None, True),
    "grad_clip_norm": ("float", 0, None, False),
    "target_update_interval": ("int", 1, None, True),
    "gradient_steps": ("int", -1, None, True),
    "bc_steps": ("int", 0, None, True),
    "augmentation_pad": ("int", 0, None, True),
    "frame_stack": ("int", 1, None, True),
    "stats_window_size": ("int", 1, None, True),
    "per_alpha": ("float", 0, None, True),
    "per_beta": ("float", 0, None, True),
    # policy_kwargs
    "latent_dim": ("int", 1, None, True),
    "mlp_dim": ("int", 1, None, True),
    "enc_dim": ("int", 1, None, True),
    "iterations": ("int", 1, None, True),
    "num_samples": ("int", 1, None, True),
    "num_elites": ("int", 1, None, True),
    "num_pi_trajs": ("int", 0, None, True),
    "mixture_coef": ("float", 0, None, True),
    "temperature": ("float", 0, None, False),
    "momentum": ("float", 0, 1, True),
    "min_std": ("float", 0, None, True),
    "max_std": ("float", 0, None, True),
    "planning_seed": ("int", 0, None, True),
}


# The shipped hyperparameter files by preset name (``figure1 --preset``); results go to ``results/<preset>``.
PRESETS = {"paper": "tdmpc_boos.yml", "v1": "tdmpc_v1.yml", "cpu": "cpu.yml"}
# A file's top-level block of run settings (RunConfig fields, not TDMPC_BOOS arguments); command-line flags win.
RUN_BLOCK = "run"
RUN_SETTING_KEYS = ("n_eval_episodes", "eval_freq", "eval_batch", "checkpoint_freq")


def default_hyperparams_path() -> Path:
    """The shipped ``tdmpc_boos.yml``."""
    return preset_path("paper")


def preset_path(name: str) -> Path:
    """The shipped hyperparameter file of a preset (``paper``, ``v1``, ``cpu``)."""
    if name not in PRESETS:
        raise ValueError(f"Unknown preset {name!r}. Valid presets: {', '.join(PRESETS)}.")
    return Path(str(resources.files("sb3_boos.hyperparams") / PRESETS[name]))


def _read_blocks(path: Path) -> dict[str, Any]:
    if not path.is_file():
        raise FileNotFoundError(f"No hyperparameter file at {path}.")
    try:
        with open(path) as file:
            blocks = yaml.safe_load(file) or {}
    except yaml.YAMLError as error:
        raise ValueError(f"{path} is not valid YAML: {error}") from None
    if not isinstance(blocks, dict):
        raise ValueError(f"{path} must map env ids (and 'default') to blocks, got {type(blocks).__name__}.")
    return blocks


def load_run_settings(path: str | Path | None = None) -> dict[str, Any]:
    """The file's ``run`` block: run settings such as ``n_eval_episodes`` (empty when the file has none)."""
    path = Path(path) if path is not None else default_hyperparams_path()
    settings = _read_blocks(path).get(RUN_BLOCK) or {}
    if not isinstance(settings, dict):
        raise ValueError(f"{path}: the '{RUN_BLOCK}' block must be a mapping of run settings, got {settings!r}.")
    unknown = sorted(set(settings) - set(RUN_SETTING_KEYS))
    if unknown:
        valid = ", ".join(RUN_SETTING_KEYS)
        raise ValueError(f"{path}: the '{RUN_BLOCK}' block takes no setting(s) {unknown}. Valid: {valid}.")
    return dict(settings)


def load_hyperparams(env_id: str, path: str | Path | None = None) -> dict[str, Any]:
    """The ``default`` block overlaid with ``env_id``'s block (either may be missing, not both), keys checked."""
    path = Path(path) if path is not None else default_hyperparams_path()
    blocks = _read_blocks(path)
    if env_id == RUN_BLOCK:
        raise ValueError(f"{path}: '{RUN_BLOCK}' is the block of run settings (load_run_settings), not an env id.")
    if env_id not in blocks and "default" not in blocks:
        raise ValueError(f"{path} has no block for {env_id!r} and no 'default' block.")
    merged = {**(blocks.get("default") or {}), **(blocks.get(env_id) or {})}
    check_keys(merged, str(path))
    return merged


def check_keys(hyperparams: dict[str, Any], where: str) -> None:
    """Raise a ``ValueError`` that lists the valid keys when a key is neither zoo format nor a TDMPC_BOOS argument."""
    unknown = sorted(set(hyperparams) - set(ZOO_KEYS) - set(ALGORITHM_KEYS))
    if unknown:
        raise ValueError(
            f"{where}: TDMPC_BOOS takes no hyperparameter(s) {unknown}. Valid keys: {', '.join(ZOO_KEYS + ALGORITHM_KEYS)}."
        )


def algorithm_kwargs(hyperparams: dict[str, Any]) -> dict[str, Any]:
    """Constructor keywords from a merged block: zoo keys dropped, ``policy_kwargs`` text evaluated as rl-zoo does."""
    kwargs = {k: v for k, v in hyperparams.items() if k in ALGORITHM_KEYS}
    if isinstance(kwargs.get("policy_kwargs"), str):
        kwargs["policy_kwargs"] = _eval_policy_kwargs(kwargs["policy_kwargs"])
    for key in ("std_schedule", "horizon_schedule"):
        if key in kwargs:
            kwargs[key] = tuple(kwargs[key])
    return kwargs


def _eval_policy_kwargs(text: str) -> dict[str, Any]:
    try:
        value = eval(text, {"__builtins__": {}, "dict": dict})  # rl-zoo: "dict(...)"
    except Exception as error:
        raise ValueError(f"policy_kwargs {text!r} cannot be read ({type(error).__name__}: {error}).") from None
    if not isinstance(value, dict):
        raise ValueError(f"policy_kwargs must be a dict or 'dict(...)', got {text!r}.")
    return value


# --- Values -------------------------------------------------------------------------------------------------------


def check_values(hyperparams: dict[str, Any], where: str) -> dict[str, Any]:
    """Every value of a merged block checked for type and range; returns the block with integral floats as ints.

    Raises a ``ValueError`` naming the key, the value and what is valid, e.g. for ``batch_size: "abc"``,
    ``batch_size: 0``, ``learning_starts: 1e9`` (YAML reads the string ``"1e9"``) or ``buffer_size: -5``.
    """
    check_keys(hyperparams, where)
    checked = dict(hyperparams)
    annotations = {k: p for k, p in inspect.signature(TDMPC_BOOS.__init__).parameters.items()}
    for key, value in hyperparams.items():
        if key == "policy":
            valid = tuple(TDMPC_BOOS.policy_aliases)
            if value not in valid:
                raise ValueError(f"{where}: policy must be one of {', '.join(valid)}, got {value!r}.")
        elif key == "env_kwargs":
            if value is not None and not isinstance(value, dict):
                raise ValueError(f"{where}: env_kwargs must be a mapping of env keywords, got {value!r}.")
        elif key == "policy_kwargs":
            checked[key] = _check_policy_kwargs(value, where)
        elif key in ("std_schedule", "horizon_schedule"):
            checked[key] = _check_linear_schedule(key, value, where)
        elif key == "offline_schedule":
            if value is not None:
                from sb3_boos.schedules import OfflineSchedule, parse_schedule

                if not isinstance(value, (str, OfflineSchedule)):
                    raise ValueError(f"{where}: offline_schedule must be text such as 'exponential(...)', got {value!r}.")
                try:
                    parse_schedule(value)
                except ValueError as error:
                    raise ValueError(f"{where}: {error}") from None
        elif key == "demos":
            checked[key] = _check_demos(value, where)
        elif key == "train_freq":
            checked[key] = _check_train_freq(value, where)
        elif key == "n_timesteps":
            checked[key] = _check_number(key, value, where, annotation="int")
        elif key in annotations:
            checked[key] = _check_number(key, value, where, annotation=str(annotations[key].annotation))
    return checked


def _check_policy_kwargs(value: Any, where: str) -> dict[str, Any] | None:
    if value is None:
        return None
    try:
        kwargs = _eval_policy_kwargs(value) if isinstance(value, str) else value
    except ValueError as error:
        raise ValueError(f"{where}: {error}") from None
    if not isinstance(kwargs, dict):
        raise ValueError(f"{where}: policy_kwargs must be a dict or 'dict(...)', got {value!r}.")
    unknown = sorted(set(kwargs) - set(POLICY_KEYS))
    if unknown:
        raise ValueError(f"{where}: policy_kwargs take no key(s) {unknown}. Valid keys: {', '.join(POLICY_KEYS)}.")
    annotations = inspect.signature(TDMPCPolicy.__init__).parameters
    checked = dict(kwargs)
    for key, item in kwargs.items():
        if key == "act_with":
            from sb3_boos.tdmpc.policies import ACT_WITH

            if item not in ACT_WITH:
                raise ValueError(f"{where}: policy_kwargs act_with must be one of {ACT_WITH}, got {item!r}.")
        elif key == "cnn_layers":
            if not _is_layer_list(item):
                raise ValueError(
                    f"{where}: policy_kwargs cnn_layers must be (channels, kernel, stride) triples of positive integers, "
                    f"got {item!r}."
                )
        elif key != "optimizer_kwargs":
            checked[key] = _check_number(f"policy_kwargs {key}", item, where, str(annotations[key].annotation), key)
    if isinstance(value, str):
        return value if checked == kwargs else checked
    return checked


def _is_layer_list(value: Any) -> bool:
    try:
        return len(value) > 0 and all(len(layer) == 3 and all(_is_int(x) and x >= 1 for x in layer) for layer in value)
    except TypeError:
        return False


def _check_linear_schedule(key: str, value: Any, where: str) -> list[float]:
    if not isinstance(value, (list, tuple)) or len(value) != 3 or not all(_is_number(x) for x in value):
        raise ValueError(f"{where}: {key} must be [start, end, steps] (three numbers), got {value!r}.")
    if value[2] < 1 or float(value[2]) != int(value[2]):
        raise ValueError(f"{where}: {key}'s steps must be an integer >= 1, got {value[2]!r}.")
    return [value[0], value[1], int(value[2])]


def _check_demos(value: Any, where: str) -> Any:
    if value is None or isinstance(value, str):
        if isinstance(value, str) and not Path(value).is_file():
            raise ValueError(f"{where}: demos {value!r} is not a number of shipped demos and no file at that path.")
        return value
    if not _is_int(value) or value < 0:
        raise ValueError(f"{where}: demos must be a number of shipped demos (an integer >= 0), a file path or null, "
                         f"got {value!r}.")  # fmt: skip
    return int(value) or None


def _check_train_freq(value: Any, where: str) -> Any:
    if _is_int(value) and value >= 1:
        return int(value)
    if (
        isinstance(value, (list, tuple))
        and len(value) == 2
        and _is_int(value[0])
        and value[0] >= 1
        and value[1]
        in (
            "step",
            "episode",
        )
    ):
        return [int(value[0]), value[1]]
    raise ValueError(f"{where}: train_freq must be an integer >= 1 or [n, 'step' | 'episode'], got {value!r}.")


def _is_int(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def _check_number(name: str, value: Any, where: str, annotation: str, range_key: str | None = None) -> Any:
    """Check one value against its annotation (``"int"``, ``"float | None"``, ...) and :data:`RANGES`."""
    kinds = {part.strip() for part in annotation.replace("'", "").split("|")}
    if value is None:
        if "None" in kinds:
            return None
        raise ValueError(f"{where}: {name} must be set (null is not valid).")
    if "bool" in kinds:
        if not isinstance(value, bool):
            raise ValueError(f"{where}: {name} must be true or false, got {value!r}.")
        return value
    rule = RANGES.get(range_key or name)
    kind = rule[0] if rule else ("int" if "int" in kinds and "float" not in kinds else "float" if "float" in kinds else None)
    if kind is None:
        if "str" in kinds and not isinstance(value, str):
            raise ValueError(f"{where}: {name} must be text, got {value!r}.")
        return value
    hint = ""
    if isinstance(value, str):
        try:
            float(value)
            hint = (" (YAML 1.1 reads a number such as 1e9 without a decimal point as text: write 1.0e+9 or "
                    "1000000000)")  # fmt: skip
        except ValueError:
            pass
    if not _is_number(value):
        raise ValueError(f"{where}: {name} must be {'an integer' if kind == 'int' else 'a number'}, got {value!r}{hint}.")
    if kind == "int":
        if float(value) != int(value):
            raise ValueError(f"{where}: {name} must be an integer, got {value!r}.")
        value = int(value)
    if rule is not None:
        _, low, high, low_inclusive = rule
        too_low = low is not None and (value < low if low_inclusive else value <= low)
        if too_low or (high is not None and value > high):
            low_text = f"{'>=' if low_inclusive else '>'} {low}" if low is not None else ""
            high_text = f"<= {high}" if high is not None else ""
            raise ValueError(f"{where}: {name} must be {' and '.join(t for t in (low_text, high_text) if t)}, got {value!r}.")
    return value
