"""An application: the paper's controller side by side with simpler designs (``ptac-cosim
compare``): ``run`` the comparison's variants of one experiment and its table, ``baselines`` the
linear baseline's design (LQR or pole placement)."""
