"""The DAPG Adroit expert policies (Rajeswaran et al., RSS 2018), as plain arrays run with numpy.

The published policies are pickles of ``mjrl`` objects. :func:`convert_pickle` reads one without ``mjrl`` and writes
its weights and normalisers to an ``.npz`` file; the package ships those files (``experts/<task>.npz``, Apache-2.0,
see ``experts/NOTICE``) and :class:`DAPGExpert` runs them. Convert again with
``python -m sb3_boos.demos.dapg SRC_DIR`` where SRC_DIR holds ``door-v0.pickle`` and the others.
"""

from __future__ import annotations

import argparse
import contextlib
import pickle
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

ADROIT_EXPERT_TASKS = ("door", "hammer", "pen", "relocate")


class _Anything:
    """Stands in for the ``mjrl`` classes: keeps the pickled attributes, runs no code."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        pass

    def __setstate__(self, state: Any) -> None:
        self.__dict__.update(state if isinstance(state, dict) else {"state": state})


def _module_stand_in() -> type:
    import torch

    class FCNetwork(torch.nn.Module):
        def __init__(self, *args: Any, **kwargs: Any) -> None:
            super().__init__()

    return FCNetwork


class _DAPGUnpickler(pickle.Unpickler):
    def find_class(self, module: str, name: str) -> Any:
        if module == "mjrl.policies.gaussian_mlp" and name == "MLP":
            return _Anything
        if module == "mjrl.utils.fc_network" and name == "FCNetwork":
            return _module_stand_in()
        if name == "_get_thnn_function_backend":  # gone from modern torch; the object only stored its result
            return lambda *args, **kwargs: None
        return super().find_class(module, name)


def convert_pickle(path: str | Path) -> dict[str, np.ndarray]:
    """Weights (``w0``, ``b0``, ...), normalisers and ``log_std`` of one published DAPG policy pickle."""
    with open(path, "rb") as file:
        policy = _DAPGUnpickler(file).load()
    network = policy.model
    arrays = {}
    for i, layer in enumerate(network.fc_layers):
        arrays[f"w{i}"] = layer.weight.detach().numpy().astype(np.float64)
        arrays[f"b{i}"] = layer.bias.detach().numpy().astype(np.float64)
    for name in ("in_shift", "in_scale", "out_shift", "out_scale"):
        arrays[name] = np.asarray(getattr(network, name).detach().numpy(), dtype=np.float64)
    arrays["log_std"] = policy.log_std.detach().numpy().astype(np.float64)
    return arrays


class DAPGExpert:
    """Mean action of a DAPG policy: ``mlp((obs - in_shift) / (in_scale + 1e-8)) * out_scale + out_shift``.

    :param task: ``"door"``, ``"hammer"``, ``"pen"`` or ``"relocate"``
    :param path: an ``.npz`` written by :func:`convert_pickle`; default the shipped file
    """

    def __init__(self, task: str, path: str | Path | None = None) -> None:
        if task not in ADROIT_EXPERT_TASKS:
            raise ValueError(f"No DAPG expert for {task!r}. Valid: {', '.join(ADROIT_EXPERT_TASKS)}.")
        if path is None:
            opened = resources.as_file(resources.files("sb3_boos.demos") / "experts" / f"{task}.npz")
        else:
            opened = contextlib.nullcontext(Path(path))
        with opened as file, np.load(file) as data:
            self.params = {key: data[key] for key in data.files}
        self.n_layers = sum(key.startswith("w") for key in self.params)
        self.task = task

    def __call__(self, state_obs: np.ndarray) -> np.ndarray:
        """Action in [-1, 1], ``(action_dim,)``, for the gymnasium-robotics v1 state vector ``(obs_dim,)``."""
        p = self.params
        x = (np.asarray(state_obs, np.float64) - p["in_shift"]) / (p["in_scale"] + 1e-8)
        for i in range(self.n_layers):
            x = x @ p[f"w{i}"].T + p[f"b{i}"]
            if i < self.n_layers - 1:
                x = np.tanh(x)
        return np.clip(x * p["out_scale"] + p["out_shift"], -1.0, 1.0).astype(np.float32)


def main() -> None:
    parser = argparse.ArgumentParser(description="Convert the DAPG policy pickles to the .npz files we ship.")
    parser.add_argument("src", help="folder with door-v0.pickle, hammer-v0.pickle, pen-v0.pickle, relocate-v0.pickle")
    parser.add_argument("--out", default=str(Path(__file__).parent / "experts"))
    args = parser.parse_args()
    for task in ADROIT_EXPERT_TASKS:
        arrays = convert_pickle(Path(args.src) / f"{task}-v0.pickle")
        target = Path(args.out) / f"{task}.npz"
        np.savez(target, **arrays)
        print(f"{task}: layers {[arrays[f'w{i}'].shape for i in range(sum(k.startswith('w') for k in arrays))]} -> {target}")


if __name__ == "__main__":
    main()
