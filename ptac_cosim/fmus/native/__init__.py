"""The native build target: self-contained FMI 2.0 and FMI 3.0 Co-Simulation FMUs in C.

The same laws and plants as the pythonfmu FMUs, compiled from C: the FMI layer
(``c/ptac_fmi2.c``, or ``c/ptac_fmi3.c`` with ``fmi_version=3``), the model glue
(``c/ptac_ctrl_fmu.c``, ``c/ptac_plant_fmu.c``), the numerics (``c/ptac_ctrl.c``,
``c/ptac_plant.c``), the law unit printed from the synthesis graph
(:func:`ptac_cosim.synthesis.law_c_sources`) and the variable table printed from
:mod:`ptac_cosim.fmus.variables` (:mod:`.ctable`). Build one with
``ptac_cosim.fmus.build.build_fmu(target, out_dir, backend="native")``
(:func:`.builder.build_native_fmu`).

Modules: :mod:`.builder` (the build), :mod:`.ctable` (the table in C),
:mod:`.model_description` (modelDescription.xml), :mod:`.model_description3` (its FMI 3.0
form and ``buildDescription.xml``), :mod:`.compilers` (cc, ziglang's cross
targets, universal Mach-O), :mod:`.binaries` (PE and Mach-O export readers).
"""

from .builder import build_native_fmu

__all__ = ["build_native_fmu", "EARLY_RETURN_FACTOR", "EARLY_RETURN_DELTA"]

#: Early return of the FMI 3.0 controller (``c/ptac_ctrl_fmu.h``): the longest step it takes when
#: the importer allowed early return is this factor times its ``h_next`` ...
EARLY_RETURN_FACTOR = 1.0
#: ... and its grid lands on T(1 − δ) with this δ, then on T (``docs/native.md``, "Early return").
EARLY_RETURN_DELTA = 1e-6
