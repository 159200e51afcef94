"""Proof that TDMPC_BOOS learns: sparse-reward pixels, 5 demos, a CPU budget of seconds.

The configuration is the shipped ``BOOS/point-reach-v0`` block of ``tdmpc_boos.yml``; ``benchmarks/
point_reach_learning.py`` runs the same comparison over several seeds.
"""

import importlib.util
from pathlib import Path

import pytest

_spec = importlib.util.spec_from_file_location(
    "point_reach_learning", Path(__file__).resolve().parents[1] / "benchmarks" / "point_reach_learning.py"
)
point_reach_learning = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(point_reach_learning)


@pytest.fixture(scope="module")
def success_rates():
    run = point_reach_learning.train_and_evaluate
    return {"boos": run(with_demos=True, seed=0), "tdmpc": run(with_demos=False, seed=0)}


def test_boos_with_five_demos_solves_the_pixel_task(success_rates):
    assert success_rates["boos"] >= 0.8, success_rates


def test_the_same_budget_without_demos_does_clearly_worse(success_rates):
    assert success_rates["tdmpc"] <= success_rates["boos"] - 0.4, success_rates
