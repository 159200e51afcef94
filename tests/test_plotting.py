import json

import numpy as np
import pytest

from sb3_boos.cli import main as cli
from sb3_boos.plotting import aligned_scores, collect_curves, compute, final_aggregates, interval_estimates
from sb3_boos.run_folder import EvaluationLog, EvaluationRow


def append_evaluation(folder, step, success, n=30):
    successes = np.arange(n) < round(success * n)
    EvaluationLog(folder).append(EvaluationRow(step, 2 * step, successes, successes.astype(float), np.full(n, 100)))


def synthetic_results(root, tasks=("BOOS_mw-pick-place-v0", "BOOS_adroit-door-v0"), seeds=3):
    rng = np.random.default_rng(0)
    for task in tasks:
        for method, level in (("boos", 0.8), ("tdmpc-ft", 0.3)):
            for seed in range(seeds):
                folder = root / task / method / f"seed_{seed}"
                folder.mkdir(parents=True)
                for step in (1000, 2000, 3000):
                    append_evaluation(folder, step, level * step / 3000 + rng.uniform(0, 0.1))
        folder = root / task / "bc" / "seed_0"
        folder.mkdir(parents=True)
        append_evaluation(folder, 0, 0.1)


def test_plot_draws_one_panel_per_task_with_intervals(tmp_path, capsys):
    synthetic_results(tmp_path)
    cli(["plot", str(tmp_path), "--reps", "200"])
    png, pdf = tmp_path / "figure1.png", tmp_path / "figure1.pdf"
    assert png.stat().st_size > 10_000 and pdf.stat().st_size > 1000
    aggregates = json.loads((tmp_path / "aggregates.json").read_text())
    methods = aggregates["methods"]
    assert aggregates["tasks"] == ["BOOS_adroit-door-v0", "BOOS_mw-pick-place-v0"]
    assert methods["boos"]["iqm"] > methods["tdmpc-ft"]["iqm"] and methods["boos"]["seeds"] == 3
    low, high = methods["boos"]["mean_ci"]
    assert low <= methods["boos"]["mean"] <= high
    # BOOS ends above TD-MPC-FT on every seed of both tasks: it improves on it with probability 1
    assert aggregates["probability_of_improvement"]["tdmpc-ft"]["p"] == pytest.approx(1.0)
    door = aggregates["final_by_task"]["BOOS_adroit-door-v0"]
    assert door["bc"]["seeds"] == 1 and door["bc"]["mean"] == pytest.approx(0.1)
    assert door["boos"]["env_steps"] == 6000 and door["boos"]["ci"][0] <= door["boos"]["mean"] <= door["boos"]["ci"][1]
    table = (tmp_path / "final_success.md").read_text().splitlines()
    assert table[0] == "| task | env steps | BC only | TD-MPC fine-tuning | BOOS (ours) |"
    assert table[2].startswith("| adroit-door | 6,000 | 10% [10, 10] (1) | ") and len(table) == 4
    assert "wrote" in capsys.readouterr().out


def test_aggregates_cover_only_the_tasks_every_method_ran(tmp_path):
    synthetic_results(tmp_path)
    folder = tmp_path / "BOOS_adroit-pen-v0" / "bc" / "seed_0"  # BC alone on a third task
    folder.mkdir(parents=True)
    append_evaluation(folder, 0, 0.9)
    aggregates = final_aggregates(collect_curves(tmp_path), reps=100)
    assert aggregates["tasks"] == ["BOOS_adroit-door-v0", "BOOS_mw-pick-place-v0"]
    assert aggregates["methods"]["bc"]["mean"] == pytest.approx(0.1)


def test_curves_and_intervals():
    scores = np.array([[0.0, 0.5, 1.0], [0.2, 0.7, 1.0], [0.1, 0.6, 1.0]])
    mean, interval = interval_estimates(scores, reps=300)
    np.testing.assert_allclose(mean, scores.mean(axis=0))
    assert interval.shape == (2, 3) and (interval[0] <= mean + 1e-9).all() and (interval[1] >= mean - 1e-9).all()


def test_empty_results_folder_is_a_clear_error(tmp_path, capsys):
    with pytest.raises(SystemExit):
        cli(["plot", str(tmp_path)])
    assert "No finished <env>/<method>/seed_<n>/evaluations.csv under" in capsys.readouterr().err
    with pytest.raises(FileNotFoundError):
        collect_curves(tmp_path)


def test_curves_are_in_environment_steps_and_aligned_by_step_not_by_row(tmp_path):
    for seed, steps in ((0, (1000, 2000, 3000)), (1, (1000, 3000))):  # seed 1 lost its row at 2000
        folder = tmp_path / "BOOS_adroit-door-v0" / "boos" / f"seed_{seed}"
        folder.mkdir(parents=True)
        for step in steps:
            append_evaluation(folder, step, step / 3000 + seed * 0.1)
    runs = collect_curves(tmp_path)["BOOS_adroit-door-v0"]["boos"]
    assert runs[0][:, 0].tolist() == [2000, 4000, 6000], "env steps: agent steps x action repeat"
    steps, scores = aligned_scores(runs)
    assert steps.tolist() == [2000, 6000]
    np.testing.assert_allclose(scores, [[1 / 3, 1.0], [13 / 30, 1.0]], atol=1 / 30)


def test_a_curve_with_two_rows_for_one_step_is_refused(tmp_path, capsys):
    folder = tmp_path / "BOOS_adroit-door-v0" / "boos" / "seed_0"
    folder.mkdir(parents=True)
    (folder / "evaluations.csv").write_text(
        "timesteps,success_rate,mean_return,n_episodes\n500,0.1,0,3\n500,0.2,0,3\n1000,0.3,0,3\n"
    )
    with pytest.raises(SystemExit):
        cli(["plot", str(tmp_path)])
    assert "has more than one row for step(s) [500]" in capsys.readouterr().err


def test_unfinished_runs_are_left_out_and_named(tmp_path, capsys):
    synthetic_results(tmp_path)
    running = tmp_path / "BOOS_mw-pick-place-v0" / "boos" / "seed_3"
    running.mkdir()
    (running / "config.json").write_text("{}")
    append_evaluation(running, 1000, 1.0)
    assert sorted(collect_curves(tmp_path)["BOOS_mw-pick-place-v0"]["boos"]) == [0, 1, 2]
    assert "left out 1 unfinished run(s) (config.json, no done): BOOS_mw-pick-place-v0/boos/seed_3" in capsys.readouterr().out
    (running / "done").write_text("{}")
    assert sorted(collect_curves(tmp_path)["BOOS_mw-pick-place-v0"]["boos"]) == [0, 1, 2, 3]


def test_compute_sums_the_runs_recorded_wall_time(tmp_path):
    synthetic_results(tmp_path)
    for seed, (minutes, resumed) in enumerate(((20, False), (30, True))):
        folder = tmp_path / "BOOS_adroit-door-v0" / "boos" / f"seed_{seed}"
        (folder / "timing.json").write_text(json.dumps({"wall_seconds": 60 * minutes, "resumed": resumed}))
    assert compute(tmp_path) == {"methods": {"boos": {"runs": 2, "minutes_per_run": 25.0}}, "total_hours": 0.83,
                                 "resumed": ["BOOS_adroit-door-v0/boos/seed_1"]}  # fmt: skip
