"""TD-MPC with BOOS sampling: the algorithm, its policies, the world model and the MPPI planner."""

from sb3_boos.allocator import tune_allocator
from sb3_boos.tdmpc.policies import CnnPolicy, MlpPolicy, MultiInputPolicy, TDMPCPolicy
from sb3_boos.tdmpc.tdmpc import TDMPC_BOOS

tune_allocator()  # reuse freed pixel-update temporaries instead of faulting fresh pages in (sb3_boos/allocator.py)

__all__ = ["CnnPolicy", "MlpPolicy", "MultiInputPolicy", "TDMPCPolicy", "TDMPC_BOOS"]
