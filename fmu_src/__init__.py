"""pythonfmu sources of the controller FMU (installed as ``ptac_cosim.fmus._fmu_src``)."""
