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
result.plot(out / "wing-rock_api.png")  # states, u, estimates, ||x|| and h on log axes

comparison = result.compare(result.reference())  # vs the monolithic python-control reference
print(comparison.table())
assert comparison.bands["x1"][0] == 0, "x1 left the reference band"
