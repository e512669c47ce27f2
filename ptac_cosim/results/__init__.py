"""Layer 5, results: the Trajectory every simulation returns, and what is said about it.

``trajectory`` the result type (data, with ``to_csv``, ``plot``, ``compare``, ``verdict``,
``summary``); ``metrics`` every number reported about a run; ``comparison`` one trajectory
against another; ``reports`` the summaries in words; ``plotting`` the figures; ``progress`` the
one progress bar. Nothing here simulates.
"""
