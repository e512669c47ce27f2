"""An application: CI validation. ``theory`` checks a scenario's co-simulation against what
the theorems promise and the reference bands; ``user`` a user's own system (an SSP file, or a
controller FMU and a plant FMU); ``crosscheck`` writes the FMI cross-check tree of the built FMUs."""
