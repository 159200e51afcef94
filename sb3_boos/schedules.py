"""Offline-ratio schedules: the fraction p(t) of each batch drawn from the demonstrations at iteration t.

``t`` counts sampled batches (training iterations), as in the paper's eq. (1). Each schedule is a plain callable
``schedule(t) -> p`` with ``p`` in [0, 1], validated when it is built.
"""

from __future__ import annotations

import ast
import math


def _check_fraction(name: str, value: float, *, low_open: bool = False) -> float:
    value = float(value)
    ok = (0.0 < value <= 1.0) if low_open else (0.0 <= value <= 1.0)
    if not ok or math.isnan(value):
        interval = "(0, 1]" if low_open else "[0, 1]"
        raise ValueError(f"{name} must be in {interval}, got {value!r}.")
    return value


class OfflineSchedule:
    """Base class: ``schedule(t)`` returns the offline fraction of the batch at training iteration ``t >= 0``."""

    def __call__(self, t: int) -> float:
        raise NotImplementedError

    def __repr__(self) -> str:
        params = ", ".join(f"{k}={v!r}" for k, v in vars(self).items())
        return f"{type(self).__name__}({params})"

    def __eq__(self, other: object) -> bool:
        return type(self) is type(other) and vars(self) == vars(other)


class ExponentialDecay(OfflineSchedule):
    """BOOS, eq. (1): ``p(t) = max(alpha * exp(-beta * t), p_min)``.

    With the defaults p(0) = 0.75, p(1e5) = 0.679, p(1e6) = 0.276, and the floor 0.25 holds from t = ln(3) / beta.

    :param alpha: initial offline fraction, in (0, 1]
    :param beta: decay rate per training iteration, > 0
    :param p_min: floor, in (0, 1] and at most ``alpha``
    """

    def __init__(self, alpha: float = 0.75, beta: float = 1e-6, p_min: float = 0.25) -> None:
        self.alpha = _check_fraction("alpha", alpha, low_open=True)
        if not float(beta) > 0 or math.isinf(beta):
            raise ValueError(f"beta must be a finite number > 0, got {beta!r}.")
        self.beta = float(beta)
        self.p_min = _check_fraction("p_min", p_min, low_open=True)
        if self.p_min > self.alpha:
            raise ValueError(f"p_min ({p_min}) must not exceed alpha ({alpha}).")

    def __call__(self, t: int) -> float:
        return max(self.alpha * math.exp(-self.beta * t), self.p_min)


class LinearDecay(OfflineSchedule):
    """Linear interpolation from ``start`` to ``end`` over ``steps`` iterations, then ``end`` (MoDem's schedule).

    :param start: fraction at t = 0, in [0, 1]
    :param end: fraction from t = ``steps`` on, in [0, 1]
    :param steps: length of the ramp in training iterations, > 0
    """

    def __init__(self, start: float = 0.75, end: float = 0.25, steps: int = 50_000) -> None:
        self.start = _check_fraction("start", start)
        self.end = _check_fraction("end", end)
        if not isinstance(steps, int) or isinstance(steps, bool) or steps <= 0:
            raise ValueError(f"steps must be an integer > 0, got {steps!r}.")
        self.steps = steps

    def __call__(self, t: int) -> float:
        progress = min(max(t, 0) / self.steps, 1.0)
        return self.start + (self.end - self.start) * progress


class Constant(OfflineSchedule):
    """A fixed fraction (RLPD's symmetric sampling is ``Constant(0.5)``).

    :param p: the offline fraction, in [0, 1]
    """

    def __init__(self, p: float = 0.5) -> None:
        self.p = _check_fraction("p", p)

    def __call__(self, t: int) -> float:
        return self.p


class NoDemos(OfflineSchedule):
    """Never sample demonstrations: p(t) = 0 (TD-MPC fine-tuning after BC, or plain off-policy RL)."""

    def __call__(self, t: int) -> float:
        return 0.0


def split_batch(p: float, batch_size: int) -> tuple[int, int]:
    """Eq. (2): ``B_off = floor(p * B)`` and ``B_on = B - B_off``."""
    n_offline = math.floor(p * batch_size)
    return n_offline, batch_size - n_offline


_SCHEDULES = {"exponential": ExponentialDecay, "linear": LinearDecay, "constant": Constant, "none": NoDemos}


def parse_schedule(spec: str | OfflineSchedule) -> OfflineSchedule:
    """A schedule from text, for YAML files: ``"exponential(alpha=0.75, beta=1e-6, p_min=0.25)"``,
    ``"linear(0.75, 0.25, 50000)"``, ``"constant(0.5)"`` or ``"none"``; schedules pass through."""
    if isinstance(spec, OfflineSchedule):
        return spec
    text = str(spec).strip()
    name, _, rest = text.partition("(")
    name = name.strip().lower()
    if name not in _SCHEDULES or (rest and not rest.endswith(")")):
        raise ValueError(f"Unknown offline schedule {spec!r}. Valid: {', '.join(f'{k}(...)' for k in _SCHEDULES)}.")
    args, kwargs = [], {}
    if rest[:-1].strip():
        try:
            call = ast.parse(f"f({rest[:-1]})", mode="eval").body
            args = [ast.literal_eval(a) for a in call.args]
            kwargs = {k.arg: ast.literal_eval(k.value) for k in call.keywords}
        except (SyntaxError, ValueError) as error:
            raise ValueError(f"Cannot read the arguments of the offline schedule {spec!r}: {error}.") from None
    try:
        return _SCHEDULES[name](*args, **kwargs)
    except TypeError as error:
        raise ValueError(f"Bad arguments for the offline schedule {spec!r}: {error}.") from None
