"""sb3-boos: visual RL from sparse rewards and a handful of demonstrations (BOOS on TD-MPC, for SB3)."""

import sb3_boos.envs  # noqa: F401  (registers the BOOS/... ids)
from sb3_boos.buffers import BOOSReplayBuffer
from sb3_boos.demos import Demonstrations, load_demos, record_demos
from sb3_boos.schedules import Constant, ExponentialDecay, LinearDecay, NoDemos
from sb3_boos.tdmpc import TDMPC_BOOS

__version__ = "0.1.0"

__all__ = [
    "BOOSReplayBuffer",
    "Constant",
    "Demonstrations",
    "ExponentialDecay",
    "LinearDecay",
    "NoDemos",
    "TDMPC_BOOS",
    "load_demos",
    "record_demos",
]
