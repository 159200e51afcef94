"""The committed results are what the project's own commands make of the committed curves, and the README says what
they say."""

import json
import shutil
from pathlib import Path

import pytest

from sb3_boos.plotting import final_success_table, plot_results
from sb3_boos.run_folder import is_finished

ROOT = Path(__file__).resolve().parents[1]
PRESETS = sorted(p.parent for p in (ROOT / "results").glob("*/aggregates.json"))


def test_results_are_committed():
    assert PRESETS, "no results/<preset>/aggregates.json: run figure1 and plot (README 'Results')"


@pytest.mark.parametrize("preset", PRESETS, ids=lambda p: p.name)
def test_a_copy_of_the_curves_replots_to_the_committed_aggregates(preset, tmp_path):
    for csv in preset.glob("*/*/seed_*/evaluations.csv"):
        if not is_finished(csv.parent):
            continue  # a run still going (only on the machine that runs it: unfinished runs are never committed)
        target = tmp_path / csv.relative_to(preset)
        target.parent.mkdir(parents=True)
        shutil.copy(csv, target)
    plot_results(tmp_path, reps=200)
    committed = json.loads((preset / "aggregates.json").read_text())
    replotted = json.loads((tmp_path / "aggregates.json").read_text())
    assert replotted["tasks"] == committed["tasks"]
    for env, cells in committed["final_by_task"].items():
        for method, cell in cells.items():
            again = replotted["final_by_task"][env][method]
            assert (again["seeds"], again["env_steps"]) == (cell["seeds"], cell["env_steps"]), (env, method)
            assert again["mean"] == pytest.approx(cell["mean"]), (env, method)  # intervals are bootstrap draws
    for method, cell in committed["methods"].items():
        assert replotted["methods"][method]["mean"] == pytest.approx(cell["mean"]), method
    assert (preset / "figure1.png").stat().st_size > 10_000


@pytest.mark.parametrize("preset", PRESETS, ids=lambda p: p.name)
def test_the_readme_shows_the_committed_table(preset):
    table = (preset / "final_success.md").read_text()
    assert table == final_success_table(json.loads((preset / "aggregates.json").read_text()))
    assert table in (ROOT / "README.md").read_text(), f"README 'Results' differs from {preset / 'final_success.md'}"


@pytest.mark.parametrize("preset", PRESETS, ids=lambda p: p.name)
def test_figure1_builds_today_the_config_of_every_committed_run(preset):
    """``figure1 --preset <name>`` on a fresh clone reruns any committed cell with the same config.json."""
    from sb3_boos.figure1 import _as_record, grid
    from sb3_boos.hyperparams_io import preset_path

    finished = [c.parent for c in sorted(preset.glob("*/*/seed_*/config.json")) if is_finished(c.parent)]
    assert finished
    for run_dir in finished:
        committed = json.loads((run_dir / "config.json").read_text())
        seed = committed["seed"]
        config = grid([committed["env_id"]], [committed["method"]], seed + 1, preset, num_threads=1,
                      conf=str(preset_path(preset.name)), device="auto")[seed]  # fmt: skip
        today = _as_record(config)
        for record in (today, committed):
            record.pop("log_folder")  # the absolute path of the checkout that ran it
        assert today == committed, run_dir.relative_to(ROOT)
