"""pythonfmu sources of the plant FMUs (installed as ``ptac_cosim.fmus._plants``)."""
