"""rl-baselines3-zoo launcher: ``python -m sb3_boos.zoo train --algo tdmpc_boos --env BOOS/... -conf FILE``.

The zoo cannot learn a new algorithm through ``--gym-packages``; this adds ``tdmpc_boos`` to ``rl_zoo3.ALGOS``, makes
sure ``sb3_boos`` is imported (for the env ids) and hands over to the zoo's own ``train()``. Without ``-conf`` the
shipped ``sb3_boos/hyperparams/tdmpc_boos.yml`` is used. rl_zoo3 is an optional extra: ``pip install sb3-boos[zoo]``.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence

from sb3_boos.hyperparams_io import default_hyperparams_path
from sb3_boos.tdmpc.tdmpc import TDMPC_BOOS


def main(argv: Sequence[str] | None = None) -> None:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] != "train":
        raise SystemExit("usage: python -m sb3_boos.zoo train --algo tdmpc_boos --env BOOS/mw-pick-place-v0 [zoo options]")
    try:
        import rl_zoo3
        import rl_zoo3.train
    except ImportError:
        raise SystemExit("rl_zoo3 is not installed: pip install 'sb3-boos[zoo]' (or pip install rl_zoo3).") from None
    rl_zoo3.ALGOS["tdmpc_boos"] = TDMPC_BOOS
    args = argv[1:]
    if "-conf" not in args and "--conf-file" not in args:
        args += ["-conf", str(default_hyperparams_path())]
    if "--gym-packages" not in args:
        args += ["--gym-packages", "sb3_boos"]
    sys.argv = ["rl_zoo3.train", *args]
    rl_zoo3.train.train()


if __name__ == "__main__":
    main()
