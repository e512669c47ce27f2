"""The package's version: stamped into what it writes (FMUs' generation tool, SSP files, the
cross-check tree, the reference cache's keys) and printed by ``ptac-cosim --version``."""

__version__ = "0.1.0"
