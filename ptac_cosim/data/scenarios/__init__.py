"""The scenarios shipped with ptac-cosim (``ptac-cosim run NAME``); see :mod:`ptac_cosim.config.scenario`."""
