#!/usr/bin/env python3
"""Build every FMU of the project into build/fmus/ (thin wrapper over ``ptac-cosim build``).

Usage: python build.py [--out DIR] [--target pythonfmu|native] [--only NAME ...] [--force]

``--target native`` builds the self-contained C FMUs into DIR/native
(``ptac_cosim.fmus.build.build_all(backend_dir(DIR, "native"), backend="native")``); the
default, pythonfmu, builds into DIR as always.
"""

import sys

from ptac_cosim.cli import main

if __name__ == "__main__":
    sys.exit(main(["build", *sys.argv[1:]]))
