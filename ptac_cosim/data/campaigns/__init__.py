"""Campaign specs shipped with ptac-cosim (``ptac-cosim campaign NAME``); see :mod:`ptac_cosim.campaign`."""
