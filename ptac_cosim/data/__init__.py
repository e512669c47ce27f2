"""The data shipped with the package: ``scenarios/`` (``ptac-cosim run NAME``), ``campaigns/``
(``ptac-cosim campaign NAME``) and ``references/`` (the reference trajectories ``validate``
compares the co-simulation with)."""
