import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import gymnasium as gym
import pytest
import yaml

from sb3_boos.cli import main as cli
from sb3_boos.hyperparams_io import algorithm_kwargs, default_hyperparams_path, load_hyperparams
from sb3_boos.tdmpc.tdmpc import TDMPC_BOOS
from sb3_boos.training import make_config, method_kwargs, read_evaluations, train

HEADLINE_IDS = [f"BOOS/{t}-v0" for t in ("mw-pick-place", "mw-box-close", "mw-assembly", "adroit-door",
                                         "adroit-hammer", "adroit-pen")]  # fmt: skip


def test_shipped_yaml_has_the_paper_values_for_every_headline_id():
    blocks = yaml.safe_load(default_hyperparams_path().read_text())
    assert "default" in blocks
    for env_id in HEADLINE_IDS:
        hp = load_hyperparams(env_id)
        assert hp["n_timesteps"] == 100_000 and hp["demos"] == 5
        assert hp["offline_schedule"] == "exponential(alpha=0.75, beta=1e-6, p_min=0.25)"


@pytest.mark.parametrize("env_id", HEADLINE_IDS)
def test_yaml_builds_a_model_for_every_headline_id(env_id):
    hp = load_hyperparams(env_id)
    kwargs = algorithm_kwargs(hp)
    kwargs.update(buffer_size=1000, demos=1)  # small, but the file's own networks and schedule
    env = gym.make(env_id)
    model = TDMPC_BOOS(hp["policy"], env, seed=0, **kwargs)
    assert model.replay_buffer.schedule(0) == 0.75 and len(model.demos) == 1
    assert model.policy.model.latent_dim == 50 and model.policy.planner.num_samples == 512
    env.close()


def test_methods_map_to_the_paper_configurations():
    hp = load_hyperparams("BOOS/mw-pick-place-v0")
    assert method_kwargs("tdmpc", hp)["demos"] is None
    assert method_kwargs("tdmpc-ft", hp)["offline_schedule"](0) == 0.0
    assert method_kwargs("bc", hp)["policy_kwargs"]["act_with"] == "prior"
    assert method_kwargs("boos", hp)["offline_schedule"] == "exponential(alpha=0.75, beta=1e-6, p_min=0.25)"


def test_cpu_smoke_trains_end_to_end(tmp_path, capsys):
    cli(["train", "--env", "BOOS/point-reach-v0", "--cpu-smoke", "--log-folder", str(tmp_path)])
    run = tmp_path / "BOOS_point-reach-v0" / "boos" / "seed_0"
    for name in ("done", "last_model.zip", "best_model.zip", "config.json", "evaluations.csv"):
        assert (run / name).is_file(), name
    rows = read_evaluations(run / "evaluations.csv")
    assert [row["timesteps"] for row in rows] == [500, 1000]
    assert any((run / "tensorboard").rglob("events.out.tfevents.*"))
    assert "run finished" in capsys.readouterr().out


def test_bc_method_evaluates_the_cloned_policy_once(tmp_path):
    config = make_config("BOOS/point-reach-v0", "bc", cpu_smoke=True, log_folder=str(tmp_path), progress_bar=False)
    run = train(config)
    assert [row["timesteps"] for row in read_evaluations(run / "evaluations.csv")] == [0]


def test_finished_runs_are_skipped(tmp_path):
    config = make_config("BOOS/point-reach-v0", "bc", cpu_smoke=True, log_folder=str(tmp_path), progress_bar=False)
    run = train(config)
    stamp = (run / "evaluations.csv").stat().st_mtime_ns
    train(config)
    assert (run / "evaluations.csv").stat().st_mtime_ns == stamp


def test_a_run_killed_mid_way_resumes_from_its_checkpoint(tmp_path):
    command = [sys.executable, "-m", "sb3_boos", "train", "--env", "BOOS/point-reach-v0", "--cpu-smoke", "--n-timesteps",
               "1600", "--checkpoint-freq", "400", "--eval-freq", "400", "--log-folder", str(tmp_path)]  # fmt: skip
    run = tmp_path / "BOOS_point-reach-v0" / "boos" / "seed_0"
    process = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=os.environ.copy())
    deadline = time.time() + 240
    while time.time() < deadline and not (run / "checkpoints" / "step_000000800" / "state.json").is_file():
        time.sleep(0.2)
    process.send_signal(signal.SIGKILL)
    process.wait()
    assert not (run / "done").exists(), "killed before the end"
    latest = (run / "checkpoints" / "latest").read_text()
    state = json.loads((run / "checkpoints" / latest / "state.json").read_text())
    assert state["num_timesteps"] >= 800
    cli(["train", "--resume", str(run)])
    assert (run / "done").read_text() == "1600"
    steps = [row["timesteps"] for row in read_evaluations(run / "evaluations.csv")]
    assert steps == [400, 800, 1200, 1600], "every evaluation once, none lost, none duplicated"
    resumed = TDMPC_BOOS.load(run / "last_model.zip")
    assert resumed.num_timesteps == 1600 and resumed.bc_done


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--env", "BOOS/mw-pick-plac-v0"], "Unknown env id 'BOOS/mw-pick-plac-v0'"),
        (["--method", "sac"], "Unknown method 'sac'. Valid methods: boos, tdmpc-ft, bc, tdmpc"),
    ],
)
def test_bad_input_fails_before_training(argv, message, tmp_path, capsys):
    with pytest.raises(SystemExit):
        cli(["train", "--cpu-smoke", "--log-folder", str(tmp_path), *argv])
    assert message in capsys.readouterr().err
    assert not list(tmp_path.rglob("*.zip"))


def test_unknown_yaml_key_fails_before_training(tmp_path, capsys):
    conf = tmp_path / "mine.yml"
    conf.write_text("BOOS/point-reach-v0:\n  n_timesteps: 100\n  learning_rat: 0.1\n")
    with pytest.raises(SystemExit):
        cli(["train", "--env", "BOOS/point-reach-v0", "-conf", str(conf), "--log-folder", str(tmp_path)])
    err = capsys.readouterr().err
    assert "takes no hyperparameter(s) ['learning_rat']" in err and "learning_rate" in err


def test_unwritable_log_folder_fails_before_training(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    with pytest.raises(ValueError, match="is not writable"):
        make_config("BOOS/point-reach-v0", log_folder=str(blocker / "logs"))


def test_demos_that_do_not_fit_fail_before_training(tmp_path):
    from sb3_boos.demos import shipped_demo_path

    config = make_config("BOOS/mw-pick-place-v0", cpu_smoke=True, log_folder=str(tmp_path), progress_bar=False,
                         overrides={"demos": str(shipped_demo_path("mw-assembly"))})  # fmt: skip
    with pytest.raises(ValueError):
        train(config)
    assert not list(Path(tmp_path).rglob("*.zip"))


def test_zoo_launcher_runs_a_few_steps(tmp_path):
    pytest.importorskip("rl_zoo3", reason="rl_zoo3 is an optional extra (pip install sb3-boos[zoo])")
    conf = tmp_path / "zoo.yml"
    conf.write_text(
        "BOOS/point-reach-v0:\n  n_timesteps: 60\n  policy: CnnPolicy\n  demos: 2\n  learning_starts: 30\n"
        "  batch_size: 8\n  buffer_size: 500\n  horizon: 3\n  bc_steps: 5\n"
        '  policy_kwargs: "dict(latent_dim=8, mlp_dim=16, enc_dim=16, cnn_layers=((4, 3, 2), (4, 3, 2)), '
        'num_samples=16, num_elites=4, iterations=2)"\n'
    )
    result = subprocess.run(
        [sys.executable, "-m", "sb3_boos.zoo", "train", "--algo", "tdmpc_boos", "--env", "BOOS/point-reach-v0",
         "-conf", str(conf), "-f", str(tmp_path / "zoo"), "--eval-freq", "-1", "--seed", "0"],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr[-2000:]
    assert list((tmp_path / "zoo").rglob("*.zip"))
