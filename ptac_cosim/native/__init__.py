"""The native build target: self-contained FMI 2.0 Co-Simulation FMUs in C.

The same laws and plants as the pythonfmu FMUs, compiled from C: the FMI layer
(``c/ptac_fmi2.c``), the model glue (``c/ptac_ctrl_fmu.c``, ``c/ptac_plant_fmu.c``), the
numerics (``c/ptac_ctrl.c``, ``c/ptac_plant.c``), the law unit printed from the synthesis graph
(:func:`ptac_cosim.synthesis.law_c_sources`) and the variable table printed from
:mod:`ptac_cosim.fmu_vars` (:mod:`.ctable`). Build one with
``ptac_cosim.fmu_build.build_fmu(target, out_dir, backend="native")``
(:func:`.builder.build_native_fmu`).

Modules: :mod:`.builder` (the build), :mod:`.ctable` (the table in C),
:mod:`.model_description` (modelDescription.xml), :mod:`.compilers` (cc, ziglang's cross
targets, universal Mach-O), :mod:`.binaries` (PE and Mach-O export readers).
"""

from .builder import build_native_fmu

__all__ = ["build_native_fmu"]
