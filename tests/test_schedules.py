import math

import pytest

from sb3_boos.schedules import Constant, ExponentialDecay, LinearDecay, NoDemos, split_batch


@pytest.mark.parametrize(
    "t, p, n_offline",
    [
        (0, 0.75, 192),
        (100_000, 0.75 * math.exp(-0.1), 173),  # 173.73 floors to 173
        (1_000_000, 0.75 * math.exp(-1.0), 70),  # 0.2759 * 256 = 70.6
        (2_000_000, 0.25, 64),  # past ln(3) / beta the floor holds
    ],
)
def test_exponential_decay_values_and_batch_split(t, p, n_offline):
    schedule = ExponentialDecay()
    assert schedule(t) == pytest.approx(p, rel=1e-12)
    assert split_batch(schedule(t), 256) == (n_offline, 256 - n_offline)


def test_exponential_decay_reaches_the_floor_at_ln3_over_beta():
    schedule = ExponentialDecay()
    t_floor = math.log(3) / 1e-6
    assert schedule(int(t_floor) - 1000) > 0.25
    assert schedule(int(t_floor) + 1000) == 0.25


def test_design_card_figures():
    schedule = ExponentialDecay()
    assert [round(schedule(t), 3) for t in (50_000, 100_000, 200_000)] == [0.713, 0.679, 0.614]


def test_other_schedules():
    linear = LinearDecay(0.5, 0.25, 100)
    assert [linear(t) for t in (0, 50, 100, 1000)] == [0.5, 0.375, 0.25, 0.25]
    assert Constant(0.5)(10**9) == 0.5
    assert NoDemos()(0) == 0.0
    assert split_batch(NoDemos()(0), 256) == (0, 256)
    assert split_batch(1.0, 7) == (7, 0)


@pytest.mark.parametrize(
    "build, message",
    [
        (lambda: ExponentialDecay(alpha=0.0), r"alpha must be in \(0, 1\], got 0.0"),
        (lambda: ExponentialDecay(alpha=1.5), r"alpha must be in \(0, 1\], got 1.5"),
        (lambda: ExponentialDecay(beta=0.0), "beta must be a finite number > 0, got 0.0"),
        (lambda: ExponentialDecay(beta=-1e-6), "beta must be a finite number > 0"),
        (lambda: ExponentialDecay(p_min=0.0), r"p_min must be in \(0, 1\]"),
        (lambda: ExponentialDecay(alpha=0.2, p_min=0.3), r"p_min \(0.3\) must not exceed alpha \(0.2\)"),
        (lambda: LinearDecay(start=1.2), r"start must be in \[0, 1\]"),
        (lambda: LinearDecay(steps=0), "steps must be an integer > 0, got 0"),
        (lambda: Constant(-0.1), r"p must be in \[0, 1\], got -0.1"),
        (lambda: Constant(float("nan")), r"p must be in \[0, 1\]"),
    ],
)
def test_bad_parameters_are_rejected(build, message):
    with pytest.raises(ValueError, match=message):
        build()


def test_schedules_compare_and_print_by_value():
    assert ExponentialDecay() == ExponentialDecay(0.75, 1e-6, 0.25)
    assert ExponentialDecay() != Constant(0.75)
    assert repr(Constant(0.5)) == "Constant(p=0.5)"


def test_schedules_parse_from_text():
    from sb3_boos.schedules import parse_schedule

    assert parse_schedule("exponential(alpha=0.75, beta=1e-6, p_min=0.25)") == ExponentialDecay()
    assert parse_schedule("linear(0.5, 0.25, 100)") == LinearDecay(0.5, 0.25, 100)
    assert parse_schedule("constant(0.5)") == Constant(0.5) and parse_schedule("none") == NoDemos()
    assert parse_schedule(Constant(0.2)) == Constant(0.2)
    with pytest.raises(ValueError, match="Unknown offline schedule 'cosine.1.'. Valid: exponential"):
        parse_schedule("cosine(1)")
    with pytest.raises(ValueError, match="alpha must be in"):
        parse_schedule("exponential(alpha=2)")
    with pytest.raises(ValueError, match="Bad arguments"):
        parse_schedule("constant(q=1)")
