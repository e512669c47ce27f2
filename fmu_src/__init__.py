"""pythonfmu sources of the controller FMU (installed as ``ptac_cosim._fmu_src``)."""
