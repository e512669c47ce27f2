"""Layer 4, the FMUs: everything about an FMU, from its interface to a loaded instance.

``variables`` the variable table of each FMU kind (both targets' interface); ``targets`` what
each FMU is built from and the record of a build; ``parameters`` the parameter interface at
run time (the start values a run gives each FMU, asked once per FMU); ``build`` the back ends by
target name — pythonfmu here, the self-contained C FMUs in ``native/``; ``fmi`` one loaded FMU
instance over fmpy (FMI 2.0 or 3.0).
"""
