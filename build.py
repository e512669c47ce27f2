#!/usr/bin/env python3
"""Build every FMU of the project into build/fmus/ (thin wrapper over ``ptac-cosim build``).

Usage: python build.py [--out DIR]
"""

import sys

from ptac_cosim.cli import main

if __name__ == "__main__":
    sys.exit(main(["build", *sys.argv[1:]]))
