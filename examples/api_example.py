"""The Python API in a few lines: resolve an experiment, co-simulate it, compare it, vary it.

Run: python examples/api_example.py [OUT_DIR]
"""

import sys
from pathlib import Path

from ptac_cosim import experiment, simulate

out = Path(sys.argv[1] if len(sys.argv) > 1 else "out")
out.mkdir(parents=True, exist_ok=True)

# the scenario read and validated once; FMUs are built on demand into build/fmus/ (only when out of date)
exp = experiment("wing-rock", overrides=["T=0.5"], schedule="tau", dtau=0.2, h_max=0.01)
print(f"T = {exp.T} s, the prescribed phase ends at {exp.t_check!r}; checkpoints {[c for c, _ in exp.checkpoints]}")
run = simulate(exp)  # controller FMU + plant FMU, fmpy master
print(run.summary())
run.to_csv(out / "wing-rock_api.csv")  # time first, then x1, x2, u, estimates, s, mu, gain, h_next, h

ref = simulate(exp, engine="reference")  # the monolithic python-control reference
comparison = run.compare(ref)
print(comparison.table())
print(run.verdict(comparison).line())  # the prescribed-time property and max|u| against the reference
run.plot(out / "wing-rock_api.png", reference=ref)  # states, held u, each estimate, ||x||_2 and h
assert comparison.bands["x1"][0] == 0, "x1 left the reference band"

# a variant is a replace of the experiment, not a second read of the file
later = simulate(exp.with_params(T=0.6))
print(later.verdict().line())
