"""Campaign draws the tests replay (shared by tests/test_sampled.py and tests/test_native_ctrl.py)."""

#: The robust-wing-rock draw of the Δτ 0.5 campaign (run 704, |b|/b_lower = 1.84 near T) that failed
#: with the prior's minimax reach alone: the measured lower bound of the gain makes its terminal
#: steps nearly deadbeat.
DTAU_05_DRAW = [
    ("x0", [8.6865019516735, 0.859407302400155]),
    ("controller.params.b_lower", 1.4),
    ("controller.params.b_upper", 2.6),
    ("plant.params.theta1", -30.814305249574243),
    ("plant.params.theta2", 0.7712171925417086),
    ("plant.params.b0", 2.393488957761723),
    ("simulation.stop_time", 0.5),
]
