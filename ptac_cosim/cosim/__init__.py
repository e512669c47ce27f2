"""Layer 6, co-simulation: the fmpy master and its step schedules.

``system`` wires an experiment's FMUs (built on demand) by name; ``master`` runs them
(``CoSimulation``: Gauss–Seidel exchange, recording, clean stops) with a schedule from
``schedules`` (fixed, τ-uniform, hinted; ``schedule_base`` their interface) or
``error_schedule`` (step doubling with rollback), through the stepping interface of ``stepper``;
``recorder`` a run's rows; ``master_types`` connections and failures.
"""
