"""sb3-boos: visual RL from sparse rewards and a handful of demonstrations (BOOS on TD-MPC, for SB3).

``import sb3_boos`` registers the ``BOOS/...`` env ids at once; the algorithm, the buffer and the demos API (which
need torch and SB3) load on first use, so that ``import sb3_boos.envs`` stays light for projects that only want envs.
"""

from importlib import import_module
from typing import Any

import sb3_boos.envs  # noqa: F401  (registers the BOOS/... ids)

__version__ = "0.1.0"

_LAZY = {
    "TDMPC_BOOS": "sb3_boos.tdmpc",
    "BOOSReplayBuffer": "sb3_boos.buffers",
    "OfflineRatioCallback": "sb3_boos.callbacks",
    "Demonstrations": "sb3_boos.demos",
    "load_demos": "sb3_boos.demos",
    "record_demos": "sb3_boos.demos",
    "ExponentialDecay": "sb3_boos.schedules",
    "LinearDecay": "sb3_boos.schedules",
    "Constant": "sb3_boos.schedules",
    "NoDemos": "sb3_boos.schedules",
}

__all__ = sorted(_LAZY)


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'sb3_boos' has no attribute {name!r}")
