"""The controller as a sampled-data system: what it does at each communication point.

A co-simulation master (or any FMI importer) sets the measured x at t_k, reads u, and calls
doStep(t_k, h); u is then held over [t_k, t_k + h]. How the continuous law of Theorems 1 and
2 is turned into that held u, and how the estimators move between samples, is the
*discretisation* — a controller parameter (:class:`~ptac_cosim.core.sampling.SamplingParams`),
implemented here once for every FMU target and for the sampled-data mode of the reference
(:func:`ptac_cosim.engines.sampled.simulate_sampled`):

``"emulation"``
    The paper's law evaluated at the sample and held: u_k = ρ̂ ū(t_k, x_k, est_k); the
    estimators integrated over the coming step with x held at x_k
    (:func:`~ptac_cosim.core.stepping.estimator_step`). It tends to the continuous loop as
    h → 0 and is what validation against the continuous reference uses.

``"implicit"`` (the default)
    Step-aware (:mod:`~ptac_cosim.core.implicit`, which also predicts the coming step h and
    bounds u by the known range of the input gain). The coordinate e the law drives (s for
    Theorem 2, z_n for Theorem 1) is predicted at the end of the coming step on the nominal
    chain as e⁺ = w + g·u, and u is chosen so that e⁺ satisfies the law's own decay equation at
    the step's end (backward Euler); u → the paper's ρ̂ ū as h → 0 (for Theorem 1 jointly with the
    stages' τ-step ``stage_dtau``, see ``docs/discretisation.md``).

    The Theorem 1 law is evaluated in its staged form (every intermediate stage's damping
    gain implicit over a τ-step, :meth:`~ptac_cosim.core.law.AdaptiveLaw.staged`). The
    estimators are updated over the *elapsed* step once its second sample arrives, with x held
    at that later sample (the backward rectangle rule, the mirror of emulation's forward hold),
    their rates at the step's first estimates and normalised by the regressor energy
    (:func:`~ptac_cosim.core.stepping.estimator_increment`); ρ̂ is projected onto
    [ρ̂(0), ρ_max] (sgn b = +1; mirrored for −1), so it stays monotone as the paper needs.
    ``h_next`` is the longest step over which the law's own predicted one-step contraction
    holds (:func:`~ptac_cosim.core.implicit.contraction_hint`); where a stage, the chain
    prediction or an estimate is not finite, the output carries a named refusal instead of u
    (:attr:`SampleOutput.refusal`).

The fixed-step guard and the non-stop phase (u = 0, estimators frozen for t ≥ T) hold in both
discretisations.

:class:`SamplingParams`, :data:`DISCRETISATIONS`, :data:`DEFAULT_H_MAX`, :func:`implicit_control` and the gain-bound
constants are re-exported here from :mod:`.sampling` and :mod:`.implicit`.

numpy-free apart from what :mod:`.stepping` needs: bundled into the controller FMU.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from .clock import step_dtau, tau_step
from .errors import ParameterError
from .implicit import (
    GAIN_AGREEMENT,
    GAIN_DOMINANCE,
    GAIN_MARGIN,
    contraction_hint,
    gain_interval,
    implicit_control,
    measure_gain,
    predicted_step,
    step_aware_u,
)
from .law import AdaptiveLaw, PointOutput
from .sampling import DEFAULT_H_MAX, DISCRETISATIONS, SamplingParams
from .stepping import (
    estimator_increment,
    estimator_step,
    estimator_work_error,
    fixed_step_guard_trips,
    recommended_step,
)

__all__ = [
    "DEFAULT_H_MAX",
    "DISCRETISATIONS",
    "SamplingParams",
    "SampledController",
    "SampleOutput",
    "implicit_control",
    "GAIN_AGREEMENT",
    "GAIN_DOMINANCE",
    "GAIN_MARGIN",
]


class SampleOutput(NamedTuple):
    """What the controller outputs at a communication point (floats).

    ``est`` is [θ̂, δ̂, ρ̂] at this point; ``point`` the law's evaluation there (None when the
    law is off or the guard ended the phase). ``refusal`` is '' or why no finite control exists
    here (a non-finite stage, chain prediction or estimate, named): u is then 0 and the next
    doStep is refused with it.
    """

    u: float
    mu: float
    gain: float
    diag: list[float]
    h_next: float
    est: list[float]
    point: PointOutput | None
    refusal: str = ""


def _tau_schedule_limit(dtau: float) -> float:
    """The largest Δτ of a next step equal to the last, at the end of a τ schedule's h_max phase.

    That phase steps h_max while (T − t)(1 − e^{−Δτ}) ≥ h_max, so at its last point
    T − t ≥ h_max e^{−Δτ}/(1 − e^{−Δτ}) and a further h_max step would cover at most
    −ln(2 − e^{Δτ}) in τ (∞ from Δτ = ln 2 on). The fixed-step guard must not trip there: the
    schedule is about to shrink its steps, which the controller cannot see coming.
    """
    return -math.log(2.0 - math.exp(dtau)) if dtau < math.log(2.0) else math.inf


class SampledController:
    """The controller between communication points: inputs, outputs, doStep, state.

    Parameters
    ----------
    law : AdaptiveLaw
        The continuous law (Theorem 1 or 2, or a comparison law).
    sampling : SamplingParams
        Discretisation and step rules. ``"implicit"`` needs a law with
        :attr:`~ptac_cosim.core.law.AdaptiveLaw.step_aware` (Hua et al.'s reduction and the
        linear baseline are emulated).
    t0 : float
        Start time.

    Raises
    ------
    ParameterError
        ``discretisation = "implicit"`` for a law that is not step-aware.
    """

    def __init__(self, law: AdaptiveLaw, sampling: SamplingParams, t0: float = 0.0) -> None:
        if sampling.discretisation == "implicit" and not law.step_aware:
            raise ParameterError(
                "discretisation", "implicit", f"needs the Theorem 1 or 2 law; form {law.form!r} is emulated only"
            )
        if sampling.rho_max <= abs(law.params.rho_hat0):
            raise ParameterError("rho_max", sampling.rho_max, f"must be > |rho_hat0| = {abs(law.params.rho_hat0)!r}")
        self.sampling = sampling
        self.implicit = sampling.discretisation == "implicit"
        #: the law evaluated: the staged law for the step-aware discretisation (its intermediate
        #: stages implicit, :meth:`~ptac_cosim.core.law.AdaptiveLaw.staged`), else the paper's
        self.law = law.staged(sampling.stage_c) if self.implicit else law
        self.time = float(t0)
        self.x = [0.0] * law.n
        est0 = [float(v) for v in law.params.initial_estimates]
        #: emulation: est at ``time``; implicit: est at the anchor sample
        self.est = est0
        self.anchor: tuple[float, list[float]] | None = None  # (t_a, x_a) of ``est`` (implicit)
        self.steps: tuple[float | None, float | None] = (None, None)  # (h_prev, h_last)
        self.followed = False  # whether the last step was the h_next issued before it
        self.guard_t: float | None = None
        self.known_step: float | None = None  # the coming step's length, where the caller knows it
        self.warnings: list[str] = []  # messages for the importer's log (the guard), taken by the caller
        #: implicit: [t_end, w, g·u] of the step in progress, the model's end value w + g·u at t_end
        self.gain_pred: list[float] | None = None
        #: implicit: r = |b|/b_lower measured over the last completed step (None: not measured)
        self.gain_meas: float | None = None
        self._step_model: tuple | None = None  # (r measured now, h, w, g·u) of the cached output
        self._version = 0
        self._cache_key: tuple | None = None
        self._cache: SampleOutput | None = None
        self._guard_limit = max(sampling.guard_dtau, _tau_schedule_limit(sampling.dtau))  # Δτ the guard admits
        self._guard_clear: tuple | None = None  # the (time, steps) the guard last found clear

    # ------------------------------------------------------------------ inputs
    def set_input(self, i: int, value: float) -> None:
        """Set the measured x_{i+1} (0-based ``i``)."""
        self.x[i] = float(value)
        self._version += 1

    def x_error(self) -> str:
        """Why the current inputs are refused ('' when they are finite)."""
        if all(map(math.isfinite, self.x)):
            return ""
        for i, v in enumerate(self.x):
            if not math.isfinite(v):
                return f"x{i + 1} = {v!r}: input must be finite"
        return ""

    # ------------------------------------------------------------------ outputs
    @property
    def law_on(self) -> bool:
        """Whether the law acts at the current time (before the horizon, guard not tripped)."""
        return self.guard_t is None and self.time < self.law.params.gain.horizon

    def estimates(self) -> list[float]:
        """[θ̂, δ̂, ρ̂] at the current time (the implicit law: from the anchor to the current x)."""
        if self.implicit and self.anchor is not None and not self.x_error():
            return self.output().est
        return list(self.est)

    def output(self) -> SampleOutput:
        """u, μ, K, the diagnostics, h_next and the estimates at the current time and inputs.

        Cached until the inputs, the time or the state change. Call only with finite inputs
        (:meth:`x_error`).
        """
        self._check_guard()
        key = (self._version, self.time)
        if self._cache_key != key:
            self._cache = self._compute()
            self._cache_key = key
        return self._cache

    def _current_estimates(self) -> list[float]:
        if not self.implicit or self.anchor is None:
            return list(self.est)
        t_a, x_a = self.anchor
        h = self.time - t_a
        if h <= 0:
            return list(self.est)
        end = self.time if self.guard_t is None else min(self.time, self.guard_t)
        if end <= t_a:
            return list(self.est)
        s = self.sampling
        est = estimator_increment(
            self.law, t_a, end - t_a, self._x_at(end, t_a, x_a), self.est, substeps=s.substeps, adapt_norm=s.adapt_norm
        )
        return self._project(est)

    def _x_at(self, t: float, t_a: float, x_a: list[float]) -> list[float]:
        """x at t on the segment from the anchor sample to the current one."""
        if t >= self.time:
            return list(self.x)
        frac = (t - t_a) / (self.time - t_a)
        return [a + frac * (b - a) for a, b in zip(x_a, self.x, strict=True)]

    def _project(self, est: list[float]) -> list[float]:
        """ρ̂ onto [ρ̂(0), ρ_max] (b > 0) or [−ρ_max, ρ̂(0)] (b < 0)."""
        rho0, top = self.law.params.rho_hat0, self.sampling.rho_max
        lo, hi = (rho0, top) if self.law.params.b_sign > 0 else (-top, rho0)
        est[-1] = min(max(est[-1], lo), hi)
        return est

    def _h_next(self, out: PointOutput, est: list[float]) -> float:
        """The emulated law's h_next: the τ rule capped by the gain rule (:func:`recommended_step`)."""
        s = self.sampling
        return recommended_step(
            self.law, self.time, float(out.gain), rho_hat=float(est[-1]), dtau=s.dtau, h_max=s.h_max,
            gain_factor=s.gain_factor,
        )  # fmt: skip

    def _hint(self, out: PointOutput, est: list[float]) -> tuple[float, tuple | None]:
        """The step-aware law's h_next and its model (:func:`~ptac_cosim.core.implicit.contraction_hint`).

        The candidates start from the τ step min(h_max, (T − t)(1 − e^{−Δτ})) (h_max outside the
        prescribed-time mode); the end values are taken with the estimates the elapsed step
        would give at the chain's end state where e depends on them (Theorem 1).
        """
        s, g = self.sampling, self.law.params.gain
        base = s.h_max
        if g.mode == "prescribed":
            base = min(base, tau_step(g.T, self.time, s.dtau))
        at = None
        if self.law.estimates_enter_e:
            t = self.time

            def at(h: float, y: list[float]) -> list[float]:
                inc = estimator_increment(self.law, t, h, y, est, substeps=s.substeps, adapt_norm=s.adapt_norm)
                return self._project(inc)

        return contraction_hint(
            self.law, self.time, self.x, out, est, base=base, levels=s.hint_levels, chain_substeps=s.chain_substeps,
            estimates_at=at,
        )  # fmt: skip

    def _refused(self, why: str, est: list[float], out: PointOutput | None = None) -> SampleOutput:
        """The output where no finite control exists: u = 0 and the reason (:attr:`SampleOutput.refusal`)."""
        n_diag = len(self.law.diagnostic_names)
        diag = [0.0] * n_diag if out is None else [float(v) for v in out.diag]
        mu = 0.0 if out is None else float(out.mu)
        gain = 0.0 if out is None else float(out.gain)
        return SampleOutput(0.0, mu, gain, diag, self.sampling.h_max, est, out, f"at t = {self.time!r}: {why}")

    def _law_error(self, out: PointOutput) -> str:
        """'' or which part of the law at the sample is not finite (the first stage that is not)."""
        if all(map(math.isfinite, out.diag)) and math.isfinite(out.gain) and math.isfinite(out.u):
            return ""
        names = self.law.diagnostic_names
        for i, (name, v) in enumerate(zip(names, out.diag, strict=True)):
            if not math.isfinite(v):
                where = f"stage {i + 1}: {name} = {v!r}"
                if len(names) > 1 and i > 0:
                    where += f" (the virtual control alpha{i} is not finite)"
                return f"{where}, ||x|| = {math.sqrt(sum(a * a for a in self.x)):.6g}"
        if not math.isfinite(out.gain):
            return f"stage {len(names)}: the gain K = {out.gain!r} is not finite"
        if not math.isfinite(out.u):
            return f"u = rho_hat * ubar = {out.u!r} is not finite"
        return ""

    def _compute(self) -> SampleOutput:
        self._step_model = None
        est = self._current_estimates()
        h_max = self.sampling.h_max
        n_diag = len(self.law.diagnostic_names)
        if not self.law_on:
            return SampleOutput(0.0, 0.0, 0.0, [0.0] * n_diag, h_max, est, None)
        if not all(map(math.isfinite, est)):
            names = self.law.estimate_names
            bad = [f"{name} = {v!r}" for name, v in zip(names, est, strict=True) if not math.isfinite(v)]
            return self._refused(f"the estimators: {', '.join(bad)} over the elapsed step", est)
        out = self.law.evaluate_point(self.time, self.x, est)
        if not out.active:
            return SampleOutput(0.0, 0.0, 0.0, [0.0] * n_diag, h_max, est, None)
        bad = self._law_error(out)
        if bad:
            return self._refused(bad, est, out)
        u = out.u
        if not self.implicit:
            h_next = self._h_next(out, est)
        else:
            h_next, hint_model = self._hint(out, est)
            try:
                m = self._gain_measurement()
            except (ArithmeticError, ValueError):
                m = None
            self._step_model = (m, None, None, None)
            try:
                u = self._implicit_u(out, est, h_next, m, hint=(h_next, hint_model))
            except (ArithmeticError, ValueError):  # never raised on a state this controller made itself
                u = out.u
            if not math.isfinite(u):
                return self._refused(f"the chain prediction gives u = {u!r}", est, out)
        return SampleOutput(float(u), float(out.mu), float(out.gain), list(map(float, out.diag)), h_next, est, out)

    def oracle_output(self, h: float) -> SampleOutput:
        """:meth:`output` with the coming step's length known (no prediction)."""
        self.known_step = float(h)
        self._version += 1
        return self.output()

    # ------------------------------------------------------------------ the step-aware law
    def predicted_step(self, h_next: float) -> float:
        """The step the importer is expected to take next (:func:`~ptac_cosim.core.implicit.predicted_step`)."""
        s = self.sampling
        return predicted_step(
            self.law.params.gain, self.time, self.steps, h_next=h_next, followed=self.followed,
            known_step=self.known_step, dtau=s.dtau, h_max=s.h_max,
        )  # fmt: skip

    def _gain_measurement(self) -> float | None:
        """r = |b|/b_lower measured over the step just completed, or None.

        :func:`~ptac_cosim.core.implicit.measure_gain` of the step's prediction
        (:attr:`gain_pred`) at the new sample, with the estimates the prediction used (the
        anchor's).
        """
        return measure_gain(self.law, self.gain_pred, self.time, self.x, self.est)

    def gain_interval(self, m: float | None) -> tuple[float, float]:
        """The interval [r_lo, r_hi] of r = |b|/b_lower the coming step's reach is chosen for.

        :func:`~ptac_cosim.core.implicit.gain_interval` of the last measurement
        (:attr:`gain_meas`) and ``m``, now.
        """
        return gain_interval(self.law.params.b_ratio, self.gain_meas, m)

    def _implicit_u(
        self, out: PointOutput, est: list[float], h_next: float, m: float | None = None, hint: tuple | None = None
    ) -> float:
        """The step-aware u (:func:`~ptac_cosim.core.implicit.step_aware_u`), or the emulated one.

        ``hint`` is (h, model) of the contraction hint (computed with the prior gain interval):
        its model is reused when the predicted step is its h and the interval is the prior.
        """
        if not (math.isfinite(out.psi) and math.isfinite(out.ff) and math.isfinite(out.u)):
            return out.u
        h = self.predicted_step(h_next)
        if not h > 0:
            return out.u
        # the real input gain is r·g with r = |b|/b_lower in [r_lo, r_hi]: the minimax cap
        r_lo, r_hi = self.gain_interval(m)
        if hint is not None and hint[0] == h and hint[1] is not None and (r_lo, r_hi) == (1.0, self.law.params.b_ratio):
            model = hint[1]
        else:
            model = step_aware_u(
                self.law, self.time, self.x, h, out, est, reach=2.0 / (r_lo + r_hi),
                chain_substeps=self.sampling.chain_substeps,
            )  # fmt: skip
        if model is None:
            return out.u
        u, w, g = model
        self._step_model = (m, h, w, g * u)
        return u

    # ------------------------------------------------------------------ doStep
    def _check_guard(self) -> None:
        """End the prescribed-time phase early if a fixed step would now be too large (once)."""
        if self.guard_t is not None or self._guard_clear == (self.time, self.steps):
            return
        s, p = self.sampling, self.law.params
        if not s.fixed_step_guard or p.mode != "prescribed":
            return
        h_prev, h_last = self.steps
        T, t = p.T, self.time
        limit = self._guard_limit
        if not fixed_step_guard_trips(t, T, h_last, h_prev, dtau_limit=limit):
            self._guard_clear = (t, self.steps)  # the same (t, steps) cannot trip it: not checked again
            return
        if self.implicit and self.anchor is not None:  # the estimates up to here, then frozen
            est = self._current_estimates()
            if all(math.isfinite(v) for v in est) and not self.x_error():
                self.est, self.anchor = est, (t, list(self.x))
        self.guard_t = t
        self._version += 1
        residual = math.sqrt(sum(v * v for v in self.x))
        dtau = math.inf if h_last >= T - t else step_dtau(T, t, h_last)
        self.warnings.append(
            f"fixed-step guard: at t = {t!r} (T - t = {T - t:.6g}) the importer's constant step h = {h_last!r} "
            f"is {dtau:.3g} in tau, above the guard's limit {limit:.3g} (guard_dtau = {s.guard_dtau!r}): the "
            "prescribed-time phase ends "
            f"here (u = 0, estimators frozen); residual ||x|| = {residual:.6g} "
            "(set fixed_step_guard = false to run on)"
        )

    def step(self, t: float, h: float) -> str:
        """doStep(t, h): advance to t + h. Returns '' or the reason the step is refused."""
        if t < 0:
            return f"t = {t!r}: must be >= 0 (the law starts at t = 0)"
        if not math.isfinite(t + h):
            return f"t + h = {t!r} + {h!r}: must be finite"
        bad = self.x_error() or estimator_work_error(self.law, float(h))
        if bad:
            return bad
        self._check_guard()
        if self.law_on and self.output().refusal:
            return self.output().refusal
        h_next = self.output().h_next if self.guard_t is None else None
        self.followed = h_next is not None and abs(h - h_next) <= 1e-12 * max(h, h_next)
        self.steps = (self.steps[1], float(h))
        self.known_step = None
        if self.implicit:
            est = self.output().est  # the elapsed step, integrated once for the outputs already
            if not all(map(math.isfinite, est)):
                return f"the estimates became non-finite over [{self.anchor[0]!r}, {t!r}]"
            self.est, self.anchor = est, (float(t), list(self.x))
            model = self._step_model if self.law_on else None
            self.gain_meas = None if model is None else model[0]
            self.gain_pred = None
            if model is not None and model[1] is not None and abs(h - model[1]) <= 1e-6 * h:
                self.gain_pred = [float(t) + float(h), model[2], model[3]]
        elif self.guard_t is None:
            est = estimator_step(
                self.law, float(t), float(h), np.array(self.x), np.array(self.est), substeps=self.sampling.substeps
            )
            if not np.all(np.isfinite(est)):
                return f"the estimates became non-finite over [{t!r}, +{h!r}]"
            self.est = [float(v) for v in est]
        self.time = float(t) + float(h)
        self._version += 1
        return ""

    # ------------------------------------------------------------------ state
    def get_state(self) -> dict:
        """Every internal value, as plain data (the FMU state)."""
        return {
            "x": list(self.x),
            "time": self.time,
            "est": list(self.est),
            "anchor": None if self.anchor is None else [self.anchor[0], list(self.anchor[1])],
            "steps": list(self.steps),
            "followed": self.followed,
            "guard_t": self.guard_t,
            "gain_pred": None if self.gain_pred is None else list(self.gain_pred),
            "gain_meas": self.gain_meas,
        }

    def set_state(self, state: dict) -> None:
        """Restore :meth:`get_state`'s values (checked: sizes, types, finite numbers).

        Raises
        ------
        ValueError, TypeError, KeyError
            A state that is not this controller's (nothing is changed then).
        """
        x = [float(v) for v in state["x"]]
        est = [float(v) for v in state["est"]]
        if len(x) != self.law.n or len(est) != self.law.q + 2:
            raise ValueError("the state's sizes are not this FMU's")
        anchor = state.get("anchor")
        if anchor is not None:
            anchor = (float(anchor[0]), [float(v) for v in anchor[1]])
            if len(anchor[1]) != self.law.n:
                raise ValueError("the state's sizes are not this FMU's")
        steps = tuple(None if h is None else float(h) for h in state["steps"])
        if len(steps) != 2:
            raise ValueError("the state's step history is not two steps")
        guard_t = None if state["guard_t"] is None else float(state["guard_t"])
        gain_pred = state.get("gain_pred")
        if gain_pred is not None:
            gain_pred = [float(v) for v in gain_pred]
            if len(gain_pred) != 3:
                raise ValueError("the state's gain prediction is not [t_end, w, g*u]")
        gain_meas = None if state.get("gain_meas") is None else float(state["gain_meas"])
        numbers = [*est, float(state["time"]), *(h for h in steps if h is not None)]  # x may be NaN (refused)
        numbers += [] if anchor is None else [anchor[0], *anchor[1]]
        numbers += [] if guard_t is None else [guard_t]
        numbers += ([] if gain_pred is None else gain_pred) + ([] if gain_meas is None else [gain_meas])
        if not all(math.isfinite(v) for v in numbers):
            raise ValueError("the state's values must be finite")
        time = float(state["time"])
        if any(h < 0 for h in steps if h is not None) or (anchor is not None and anchor[0] > time):
            raise ValueError("the state's times are inconsistent (steps >= 0, anchor sample <= time)")
        self.x, self.est, self.time = x, est, float(state["time"])
        self.anchor, self.steps = anchor, steps  # type: ignore[assignment]
        self.followed = bool(state.get("followed", False))
        self.guard_t = guard_t
        self.gain_pred, self.gain_meas = gain_pred, gain_meas
        self._version += 1
        self._cache_key = None
