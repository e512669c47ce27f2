"""The Python API in a few lines: co-simulate the wing-rock example, look at it, compare it.

Run: python examples/api_example.py [OUT_DIR]
"""

import sys
from pathlib import Path

from ptac_cosim import cosim

out = Path(sys.argv[1] if len(sys.argv) > 1 else "out")
out.mkdir(parents=True, exist_ok=True)

# FMUs are built on demand into build/fmus/ (only when out of date)
result = cosim.run("wing-rock", overrides=["T=0.5"], schedule="tau", dtau=0.2, h_max=0.01)
print(result.summary())

result.to_csv(out / "wing-rock_api.csv")  # time first, then x1, x2, u, estimates, s, mu, gain, h_next, h

comparison = result.compare(result.reference())  # vs the monolithic python-control reference
print(comparison.table())
print(result.verdict(comparison).line())  # the prescribed-time property and max|u| against the reference
result.plot(out / "wing-rock_api.png")  # states, held u, each estimate, ||x|| and h; the reference under them
assert comparison.bands["x1"][0] == 0, "x1 left the reference band"
