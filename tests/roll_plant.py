"""The source of a user's roll plant FMU (pythonfmu), for the tests that bring their own plant.

Wing-rock-like dynamics with the user's own names: input ``aileron``, outputs ``roll`` and
``roll_rate``, integrated by RK4 sub-steps of 1 ms inside each doStep.
"""

from __future__ import annotations

_SOURCE = """
import math

from pythonfmu import Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Real


class {cls}(Fmi2Slave):
    author = "a user"
    description = "{description}"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.aileron = 0.0
        self.roll = 0.2
        self.roll_rate = 0.0{roll0_attribute}
        cont = Fmi2Variability.continuous
        self.register_variable(Real("aileron", causality=Fmi2Causality.input, variability=cont)){roll0_variable}
        for name in ("roll", "roll_rate"):
            self.register_variable(
                Real(name, causality=Fmi2Causality.output, variability=cont, initial=Fmi2Initial.exact)
            )
{roll0_init}
    def _f(self, x1, x2):
        return x2, 2.0 * self.aileron - 26.6667 * x1 + 0.67485 * x2

    def do_step(self, current_time, step_size):
        n = max(1, math.ceil(step_size / 1e-3))
        h = step_size / n
        x1, x2 = self.roll, self.roll_rate
        for _ in range(n):
            a1, b1 = self._f(x1, x2)
            a2, b2 = self._f(x1 + 0.5 * h * a1, x2 + 0.5 * h * b1)
            a3, b3 = self._f(x1 + 0.5 * h * a2, x2 + 0.5 * h * b2)
            a4, b4 = self._f(x1 + h * a3, x2 + h * b3)
            x1 += h / 6.0 * (a1 + 2 * a2 + 2 * a3 + a4)
            x2 += h / 6.0 * (b1 + 2 * b2 + 2 * b3 + b4)
        self.roll, self.roll_rate = x1, x2
        return True
"""


def roll_plant_source(cls: str, description: str, *, roll0: bool = False) -> str:
    """The plant's FMU script; ``roll0`` adds a fixed parameter ``roll0`` that sets roll(0)."""
    return _SOURCE.format(
        cls=cls,
        description=description,
        roll0_attribute="\n        self.roll0 = 0.2" if roll0 else "",
        roll0_variable=(
            '\n        self.register_variable(Real("roll0", causality=Fmi2Causality.parameter, '
            "variability=Fmi2Variability.fixed))"
            if roll0
            else ""
        ),
        roll0_init="\n    def exit_initialization_mode(self):\n        self.roll = self.roll0\n" if roll0 else "",
    )
