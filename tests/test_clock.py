"""The prescribed-time clock (core.clock): t ↔ τ, T(1 − δ), the τ-uniform step, and that it is the only copy."""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest

from ptac_cosim.core import clock
from ptac_cosim.core.clock import (
    Clock,
    dt_dtau,
    end_time,
    step_dtau,
    tau_end,
    tau_grid,
    tau_of,
    tau_step,
    time_grid,
    time_of,
)

CORE = Path(clock.__file__).parent


@pytest.mark.parametrize("T", [0.5, 1.0, 3.7, 1e3])
def test_round_trip_t_tau_t(T: float) -> None:
    for frac in (0.0, 1e-12, 0.1, 0.5, 0.9, 1 - 1e-6, 1 - 1e-9):
        t = frac * T
        tau = tau_of(t, T)
        assert tau >= 0.0
        assert time_of(tau, T) == pytest.approx(t, rel=1e-14, abs=1e-300)
        assert dt_dtau(tau, T) == pytest.approx(T - t, rel=1e-6 if frac > 0.99 else 1e-13)
    for tau in (0.0, 0.3, 5.0, 10.0):  # t = T(1 − e^{−τ}) keeps τ to ~ε e^τ
        assert tau_of(time_of(tau, T), T) == pytest.approx(tau, rel=1e-9, abs=1e-15)


def test_end_time_and_tau_end() -> None:
    assert end_time(0.5, 1e-9) == 0.5 * (1.0 - 1e-9)
    assert end_time(2.0, 0.25) == 1.5
    for T, delta in ((0.5, 1e-9), (2.0, 0.25), (10.0, 1e-3)):
        assert tau_of(end_time(T, delta), T) == pytest.approx(tau_end(delta), rel=1e-6)
        c = Clock(T, delta)
        assert c.t_end == end_time(T, delta) and c.tau_end == -math.log(delta)
        assert c.tau(0.3 * T) == tau_of(0.3 * T, T) and c.time(0.7) == time_of(0.7, T)
        assert c.step(0.1 * T, 0.2) == tau_step(T, 0.1 * T, 0.2)


def test_tau_step_and_step_dtau_are_inverse() -> None:
    T = 0.5
    for t in (0.0, 0.2, 0.49, 0.5 - 1e-9):
        for dtau in (1e-3, 0.05, 0.2, 6.0):
            h = tau_step(T, t, dtau)
            assert 0 < h <= T - t
            assert h == (T - t) * -math.expm1(-dtau)  # the formula, bit for bit
            assert step_dtau(T, t, h) == pytest.approx(dtau, rel=1e-9)
            if T - t > 1e-6:  # (closer to T, t + h and τ(t + h) − τ(t) lose the digits)
                assert tau_of(t + h, T) - tau_of(t, T) == pytest.approx(dtau, rel=1e-6)
    assert tau_step(T, 0.1, math.inf) == T - 0.1


def test_grids_are_the_scalar_functions() -> None:
    T = 0.5
    t = np.linspace(0.0, T * (1 - 1e-9), 101)
    tau = tau_grid(t, T)
    np.testing.assert_allclose(tau, [tau_of(float(v), T) for v in t], rtol=4e-16, atol=0)  # numpy's log1p: ±1 ulp
    back = time_grid(tau, T)
    np.testing.assert_allclose(back, [time_of(float(v), T) for v in tau], rtol=4e-16, atol=0)
    np.testing.assert_allclose(back, t, rtol=1e-14, atol=1e-300)


def test_core_has_no_other_copy_of_the_clock_formulas() -> None:
    """log1p/expm1 (the t ↔ τ transform and the τ step) are written out only in core/clock.py."""
    pattern = re.compile(r"\b(?:math|np)\.(?:log1p|expm1)\(")
    offenders = [
        f"{path.name}:{i}"
        for path in sorted(CORE.glob("*.py"))
        if path.name != "clock.py"
        for i, line in enumerate(path.read_text().splitlines(), start=1)
        if pattern.search(line)
    ]
    assert offenders == []
