"""ptac-cosim: robust adaptive prescribed-time control (Ye & Song) for FMI co-simulation.

Importing this package is light: it loads neither fmpy, sympy nor python-control. The
numpy-only kernel (gain functions, laws, estimators, plant dynamics, parameters) lives in
:mod:`ptac_cosim.core`; the symbolic synthesis in :mod:`ptac_cosim.synthesis`; the monolithic
closed-loop reference in :mod:`ptac_cosim.reference`.
"""

__version__ = "0.1.0"
__all__ = ["__version__"]
