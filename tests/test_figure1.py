import dataclasses
import json

import pytest
from tiny_runs import write_tiny_conf

from sb3_boos.cli import main as cli
from sb3_boos.figure1 import available_cores, describe_grid_time, grid, run_grid
from sb3_boos.hyperparams_io import preset_path
from sb3_boos.training import make_config, read_evaluations


def test_grid_runs_in_parallel_processes_and_skips_finished_runs(tmp_path, capsys):
    argv = ["figure1", "--tasks", "BOOS/point-reach-v0", "--methods", "bc,tdmpc", "--seeds", "2", "--out", str(tmp_path),
            "--jobs", "2", "--cpu-smoke", "--n-timesteps", "400", "--eval-freq", "200"]  # fmt: skip
    cli(argv)
    runs = sorted(tmp_path.glob("*/*/seed_*"))
    assert len(runs) == 4 and all((run / "done").is_file() for run in runs)
    steps = [r["timesteps"] for r in read_evaluations(tmp_path / "BOOS_point-reach-v0/tdmpc/seed_1/evaluations.csv")]
    assert steps == [0, 200, 400]
    config = json.loads((tmp_path / "BOOS_point-reach-v0/tdmpc/seed_1/config.json").read_text())
    assert config["num_threads"] == max(available_cores() // 2, 1), "cores / jobs torch threads per worker"
    out = capsys.readouterr().out
    assert "--cpu-smoke overrides" in out and "disk: 4 runs, 2 at a time, need up to" in out
    cli(argv)
    assert "4 of 4 runs already finished; running 0" in capsys.readouterr().out


def test_bad_grid_input_fails_before_any_run(tmp_path):
    with pytest.raises(ValueError, match="Unknown method 'dqn'"):
        grid(["BOOS/point-reach-v0"], ["boos", "dqn"], 1, tmp_path)
    with pytest.raises(ValueError, match="Unknown backend 'slurm'"):
        run_grid([], backend="slurm")


def test_ray_backend_on_a_local_cluster(tmp_path):
    ray = pytest.importorskip("ray", reason="Ray is an optional extra (pip install sb3-boos[ray])")
    ray.init(num_cpus=1, include_dashboard=False, log_to_driver=False)  # Ray >= 2.40 has no local_mode
    try:
        configs = grid(["BOOS/point-reach-v0"], ["bc"], 1, tmp_path, cpu_smoke=True)
        run_grid(configs, backend="ray")
        assert (tmp_path / "BOOS_point-reach-v0/bc/seed_0/done").is_file()
    finally:
        ray.shutdown()


def test_grid_reads_the_files_run_block_and_times_new_runs_by_finished_ones(tmp_path, capsys):
    conf = write_tiny_conf(tmp_path, n_timesteps=100)
    conf.write_text(conf.read_text() + "run:\n  n_eval_episodes: 2\n")
    out = tmp_path / "results"
    argv = ["figure1", "-conf", str(conf), "--tasks", "BOOS/point-reach-v0", "--methods", "tdmpc", "--out", str(out)]
    cli([*argv, "--seeds", "1"])
    run = out / "BOOS_point-reach-v0/tdmpc/seed_0"
    assert json.loads((run / "config.json").read_text())["n_eval_episodes"] == 2
    assert [r["n_episodes"] for r in read_evaluations(run / "evaluations.csv")] == [2, 2]
    timing = json.loads((run / "timing.json").read_text())
    assert timing["wall_seconds"] > 0 and timing["resumed"] is False
    assert "no finished run with the same settings" in capsys.readouterr().out
    cli([*argv, "--seeds", "2", "--eval-episodes", "3"])  # other settings: the finished run times nothing
    assert "time: 1 run to go; no finished run with the same settings" in capsys.readouterr().out
    cli([*argv, "--seeds", "3", "--dry-run"])
    printed = capsys.readouterr().out
    assert "time: 1 of 1 run to go take about" in printed and "point-reach-v0 tdmpc seed 2: to run" in printed
    assert "point-reach-v0 tdmpc seed 1: finished" in printed
    assert not (out / "BOOS_point-reach-v0/tdmpc/seed_2/config.json").exists(), "a dry run runs nothing"
    configs = grid(["BOOS/point-reach-v0"], ["tdmpc"], 3, out, conf=str(conf))
    assert describe_grid_time(configs, jobs=2).startswith("time: 1 of 1 run to go take about")
    assert "timed from 1 run finished on the machine" in describe_grid_time(configs, jobs=2)


def test_presets_name_the_shipped_files_and_results_folders(tmp_path, monkeypatch, capsys):
    config = make_config("BOOS/adroit-pen-v0", "boos", conf=str(preset_path("cpu")), log_folder=str(tmp_path))
    assert config.n_eval_episodes == 20 and config.hyperparams["env_kwargs"]["image_size"] == 48
    assert make_config("BOOS/adroit-pen-v0", conf=str(preset_path("cpu")), log_folder=str(tmp_path),
                       n_eval_episodes=5).n_eval_episodes == 5  # fmt: skip
    with pytest.raises(SystemExit):
        cli(["figure1", "--preset", "laptop", "--tasks", "BOOS/point-reach-v0"])
    assert "Unknown preset 'laptop'. Valid presets: paper, v1, cpu." in capsys.readouterr().err
    with pytest.raises(SystemExit):
        cli(["figure1", "--preset", "cpu", "--seeds", "0", "--dry-run"])
    assert "--seeds must be at least 1, got 0." in capsys.readouterr().err


def test_an_untimed_task_is_timed_by_another_task_of_its_suite(tmp_path):
    cpu = str(preset_path("cpu"))
    timed = make_config("BOOS/mw-box-close-v0", "boos", conf=cpu, log_folder=str(tmp_path))
    timed.run_dir.mkdir(parents=True, exist_ok=True)
    (timed.run_dir / "config.json").write_text(json.dumps(dataclasses.asdict(timed), default=str))
    (timed.run_dir / "timing.json").write_text(json.dumps({"wall_seconds": 1500.0, "resumed": False}))
    (timed.run_dir / "done").write_text("{}")
    configs = [make_config(env, method, conf=cpu, log_folder=str(tmp_path))
               for env in ("BOOS/mw-pick-place-v0", "BOOS/adroit-door-v0") for method in ("boos", "tdmpc-ft")]  # fmt: skip
    line = describe_grid_time(configs, jobs=1)
    assert line.startswith("time: 1 of 4 runs to go take about 25 min with 1 at a time")
    assert "1 timed by another task of their suite; 3 runs more with no timed run to go by" in line
