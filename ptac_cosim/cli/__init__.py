"""The ``ptac-cosim`` command line.

Errors in what the user asked for (unknown scenario, invalid parameter, rejected expression,
bad override) end in one line on stderr and exit status 2, never a traceback. One module per
group of sub-commands: :mod:`.parser` (the options), :mod:`.run`, :mod:`.reference`,
:mod:`.commands` (compare, validate, build, export-ssp); ``campaign`` is
:mod:`ptac_cosim.campaign_cli`.
"""

from __future__ import annotations

import sys

from . import campaign as campaign_cli
from .commands import _cmd_build, _cmd_compare, _cmd_export_ssp, _cmd_validate
from .common import user_errors
from .parser import _parser
from .reference import _cmd_reference, _ordering  # noqa: F401 - _ordering: the tests reach for it here
from .run import _cmd_run

__all__ = ["main"]


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``ptac-cosim`` console script."""
    parser = _parser()
    args = parser.parse_args(argv)
    commands = {
        "reference": _cmd_reference,
        "run": _cmd_run,
        "compare": _cmd_compare,
        "validate": _cmd_validate,
        "build": _cmd_build,
        "export-ssp": _cmd_export_ssp,
        "campaign": campaign_cli.command,
    }
    try:
        return commands[args.command](args)
    except user_errors() as exc:
        print(f"ptac-cosim: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("ptac-cosim: interrupted", file=sys.stderr)
        return 130
