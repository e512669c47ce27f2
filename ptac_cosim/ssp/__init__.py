"""An application: SSP 1.0 files (System Structure and Parameterization). ``files`` reads and
writes the structure, ``export`` writes a scenario's closed loop, ``run`` runs any SSP system
with this project's master (``ptac-cosim run FILE.ssp``)."""
