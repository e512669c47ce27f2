"""A user's plant FMU (pythonfmu): n = 3, strict feedback, finite escape time in open loop.

    x1' = x2 + θ(t) x1²
    x2' = x3
    x3' = b(t) u + θ(t) x1 x2,        θ(t) = 1 + 0.5 sin 2t,   b(t) = 1.5 + 0.3 sin 5t

Input ``u``; outputs ``x1``, ``x2``, ``x3`` (the controller's own names, so no ``connect`` is
needed); parameters ``x1_0``, ``x2_0``, ``x3_0``: the initial state, set by the scenario's
``[plant.start]``. In open loop (u = 0) from x(0) = (1, 0, 0), x2 and x3 stay 0 and
x1 = 1 / (1 − ∫₀ᵗ θ) escapes at t ≈ 0.762 s.

Inside each doStep the held u is integrated with scipy's DOP853 at rtol 1e-10 and an absolute
tolerance 1e-10 of the step's own scale (max(‖x‖∞, h‖ẋ‖∞) at its start): the error stays relative
to the state, which the controller shrinks by nine decades towards T, and the adaptive steps follow
the fast growth a large early u or a near-escape gives (a fixed RK4 sub-step would have to be
chosen for the worst case). The step is refused — an error logged and doStep returning False,
which is a Discard for the master — when u or the state is not finite, when |x_i| passes 1e10
(the state is escaping), or after 200,000 right-hand-side evaluations; it never returns a NaN.
"""

import math

from pythonfmu import Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Real
from pythonfmu.enums import Fmi2Status
from scipy.integrate import DOP853

RTOL = 1e-10
ESCAPE = 1e10  # |x_i| beyond this: the state is escaping, the step is refused
MAX_EVALUATIONS = 200_000


class Escape3Plant(Fmi2Slave):
    author = "a user"
    description = (
        "x1' = x2 + theta x1^2, x2' = x3, x3' = b u + theta x1 x2; theta = 1 + 0.5 sin 2t, b = 1.5 + 0.3 sin 5t"
    )

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.u = 0.0
        self.x1, self.x2, self.x3 = 1.0, 0.0, 0.0
        self.x1_0, self.x2_0, self.x3_0 = 1.0, 0.0, 0.0
        cont, fixed = Fmi2Variability.continuous, Fmi2Variability.fixed
        self.register_variable(Real("u", causality=Fmi2Causality.input, variability=cont))
        for name in ("x1", "x2", "x3"):
            self.register_variable(
                Real(name, causality=Fmi2Causality.output, variability=cont, initial=Fmi2Initial.exact)
            )
        for name in ("x1_0", "x2_0", "x3_0"):
            self.register_variable(Real(name, causality=Fmi2Causality.parameter, variability=fixed))

    def exit_initialization_mode(self):
        self.x1, self.x2, self.x3 = self.x1_0, self.x2_0, self.x3_0

    def rhs(self, t, x):
        theta, b = 1.0 + 0.5 * math.sin(2.0 * t), 1.5 + 0.3 * math.sin(5.0 * t)
        return [x[1] + theta * x[0] ** 2, x[2], b * self.u + theta * x[0] * x[1]]

    def refuse(self, message):
        self.log(message, Fmi2Status.error)
        return False

    def do_step(self, current_time, step_size):
        x = [self.x1, self.x2, self.x3]
        if not all(math.isfinite(v) for v in (*x, self.u)):
            return self.refuse(f"non-finite u = {self.u!r} or state x = {x!r} at t = {current_time:.12g}")
        end = current_time + step_size
        if end <= current_time:  # a step too short to move t: nothing to integrate
            return True
        slope = self.rhs(current_time, x)
        scale = max(max(abs(v) for v in x), step_size * max(abs(v) for v in slope), 1e-300)
        solver = DOP853(self.rhs, current_time, x, end, rtol=RTOL, atol=RTOL * scale, first_step=end - current_time)
        message = None
        while solver.status == "running":
            message = solver.step()
            y = solver.y
            if not all(math.isfinite(v) for v in y) or max(abs(v) for v in y) > ESCAPE:
                state = ", ".join(f"{v:.6g}" for v in y)
                return self.refuse(f"the state escapes at t = {solver.t:.12g}: x = ({state}), u = {self.u:.6g}")
            if solver.nfev > MAX_EVALUATIONS:
                return self.refuse(f"more than {MAX_EVALUATIONS} evaluations in one step, at t = {solver.t:.12g}")
        if solver.status == "failed":
            return self.refuse(f"DOP853 failed at t = {solver.t:.12g} ({message}), u = {self.u:.6g}")
        self.x1, self.x2, self.x3 = (float(v) for v in solver.y)
        return True
