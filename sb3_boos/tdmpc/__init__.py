"""TD-MPC with BOOS sampling: the algorithm, its policies, the world model and the MPPI planner."""

from sb3_boos.tdmpc.policies import CnnPolicy, MlpPolicy, MultiInputPolicy, TDMPCPolicy
from sb3_boos.tdmpc.tdmpc import TDMPC_BOOS

__all__ = ["CnnPolicy", "MlpPolicy", "MultiInputPolicy", "TDMPCPolicy", "TDMPC_BOOS"]
