from pathlib import Path

import pytest
import yaml

from sb3_boos.hyperparams_io import (
    ALGORITHM_KEYS,
    RUN_BLOCK,
    RUN_SETTING_KEYS,
    check_values,
    default_hyperparams_path,
    load_hyperparams,
    load_run_settings,
)

SHIPPED = sorted(Path(default_hyperparams_path()).parent.glob("*.yml"))


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: p.name)
def test_every_block_of_the_shipped_files_passes_the_checks(path):
    blocks = yaml.safe_load(path.read_text())
    for env_id in set(blocks) - {RUN_BLOCK}:
        check_values(load_hyperparams(env_id, path), f"{path.name} {env_id}")
    assert set(load_run_settings(path)) <= set(RUN_SETTING_KEYS)


def test_the_run_block_holds_run_settings_only(tmp_path):
    path = tmp_path / "conf.yml"
    path.write_text("default: {n_timesteps: 10}\nrun: {n_eval_episodes: 4, learning_rate: 0.1}\n")
    with pytest.raises(ValueError, match=r"the 'run' block takes no setting\(s\) \['learning_rate'\]. Valid: n_eval_episodes"):
        load_run_settings(path)
    path.write_text("default: {n_timesteps: 10}\nrun: {n_eval_episodes: 4}\n")
    assert load_run_settings(path) == {"n_eval_episodes": 4}
    with pytest.raises(ValueError, match="'run' is the block of run settings"):
        load_hyperparams("run", path)


@pytest.mark.parametrize(
    "key, value, message",
    [
        ("prioritized", "yes", "prioritized must be true or false, got 'yes'"),
        ("tau", 0, "tau must be > 0 and <= 1, got 0"),
        ("horizon", 2.5, "horizon must be an integer, got 2.5"),
        ("gradient_steps", -2, "gradient_steps must be >= -1, got -2"),
        ("demos", -1, "demos must be a number of shipped demos"),
        ("demos", "missing.npz", "demos 'missing.npz' is not a number of shipped demos and no file at that path"),
        ("train_freq", [1, "hour"], "train_freq must be an integer >= 1 or [n, 'step' | 'episode']"),
        ("policy_kwargs", "dict(cnn_layers=((32, 7),))", "cnn_layers must be (channels, kernel, stride) triples"),
        ("policy_kwargs", "dict(act_with='mpc')", "act_with must be one of ('plan', 'prior')"),
        ("policy_kwargs", "dict(latent_dim=", "policy_kwargs 'dict(latent_dim=' cannot be read"),
        ("learning_rate", float("nan"), "learning_rate must be a number, got nan"),
    ],
)
def test_bad_values_name_the_key_and_what_is_valid(key, value, message):
    with pytest.raises(ValueError) as error:
        check_values({key: value}, "mine.yml")
    assert str(error.value).startswith("mine.yml") and message in str(error.value)


def test_new_constructor_arguments_are_checked_by_their_annotation():
    assert {"seed_updates", "prioritized"} <= set(ALGORITHM_KEYS)
    assert check_values({"seed_updates": None, "prioritized": False}, "f") == {"seed_updates": None, "prioritized": False}
    with pytest.raises(ValueError, match="seed_updates must be >= 0, got -1"):
        check_values({"seed_updates": -1}, "f")


def test_integral_floats_become_integers_and_text_numbers_get_a_hint():
    assert check_values({"buffer_size": 1.0e6, "policy_kwargs": {"num_samples": 512.0}}, "f") == {
        "buffer_size": 1_000_000,
        "policy_kwargs": {"num_samples": 512},
    }
    with pytest.raises(ValueError, match=r"YAML 1.1 reads a number such as 1e9 without a decimal point as text"):
        check_values({"buffer_size": "1e6"}, "f")
