"""Layer 3, configuration: a scenario file read once and resolved into an Experiment.

``scenario`` reads and resolves scenario files (``DEFAULTS``), ``overrides`` edits the TOML tree
(``--set``, ``[modes.*]``), ``settings`` the ``[cosim]`` and ``[validation]`` tables with the names
of the schedules and FMU targets, ``plant_fmu`` a plant FMU of one's own as configuration,
``experiment`` the resolved run, ``errors`` every configuration error, ``version`` the package's
version. Nothing here builds or runs an FMU: the layers above take an Experiment.
"""
