"""sb3-boos: visual RL from sparse rewards and a handful of demonstrations (BOOS on TD-MPC, for SB3)."""

import sb3_boos.envs  # noqa: F401  (registers the BOOS/... ids)

__version__ = "0.1.0"
