"""Layer 7, engines: ``simulate(experiment, engine)`` and what it runs.

``simulation`` the one entry point (``cosim``: the FMUs with the master; ``reference``: the
monolithic closed loop, ``reference`` with its right-hand side ``reference_rhs`` and its cache
``reference_cache``; ``sampled``: the FMUs' sampled loop without FMUs); ``run`` the one-call form
``run(scenario, **options)``. Each returns a Trajectory.
"""
