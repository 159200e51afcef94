"""Reading rl-zoo-style hyperparameter files for TDMPC_BOOS and checking every key before training starts."""

from __future__ import annotations

import inspect
from importlib import resources
from pathlib import Path
from typing import Any

import yaml

from sb3_boos.tdmpc.tdmpc import TDMPC_BOOS

# Keys of the zoo format that are not constructor arguments.
ZOO_KEYS = ("n_timesteps", "policy", "env_kwargs")
_NOT_FROM_FILES = ("self", "policy", "env", "_init_setup_model", "verbose", "device", "seed", "tensorboard_log")
ALGORITHM_KEYS = tuple(k for k in inspect.signature(TDMPC_BOOS.__init__).parameters if k not in _NOT_FROM_FILES)


def default_hyperparams_path() -> Path:
    """The shipped ``tdmpc_boos.yml``."""
    return Path(str(resources.files("sb3_boos.hyperparams") / "tdmpc_boos.yml"))


def load_hyperparams(env_id: str, path: str | Path | None = None) -> dict[str, Any]:
    """The ``default`` block overlaid with ``env_id``'s block (either may be missing, not both), keys checked."""
    path = Path(path) if path is not None else default_hyperparams_path()
    if not path.is_file():
        raise FileNotFoundError(f"No hyperparameter file at {path}.")
    with open(path) as file:
        blocks = yaml.safe_load(file) or {}
    if not isinstance(blocks, dict) or (env_id not in blocks and "default" not in blocks):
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
        kwargs["policy_kwargs"] = eval(kwargs["policy_kwargs"], {"__builtins__": {}, "dict": dict})  # rl-zoo: "dict(...)"
    for key in ("std_schedule", "horizon_schedule"):
        if key in kwargs:
            kwargs[key] = tuple(kwargs[key])
    return kwargs
