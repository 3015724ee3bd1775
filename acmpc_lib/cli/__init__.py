"""The ``acmpc`` command line (also ``python -m acmpc_lib``).

Each subcommand lives in its own module of this package and defines::

    NAME = "oned"                       # the subcommand
    HELP = "one line of help"
    def add_arguments(parser): ...      # its own flags (``--json`` is added for you)
    def run(args) -> dict: ...          # does the work, returns a JSON-able dict

Modules are discovered automatically. With ``--json`` the command prints exactly one JSON
object on stdout; without it a short human-readable summary. Any
:class:`~acmpc_lib.errors.ACMPCError` becomes one line on stderr and exit code 2.
"""

from __future__ import annotations

import argparse
import importlib
import json
import math
import pkgutil
import sys
from typing import Any

import numpy as np

from acmpc_lib.errors import ACMPCError


def to_jsonable(obj: Any) -> Any:
    """Convert numpy arrays/scalars (and nested containers) to plain JSON types.

    Non-finite floats become ``null`` so the output is strict JSON.
    """
    if isinstance(obj, dict):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return to_jsonable(obj.tolist())
    if isinstance(obj, np.bool_ | bool):
        return bool(obj)
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, np.floating | float):
        v = float(obj)
        return v if math.isfinite(v) else None
    return obj


def _commands() -> dict[str, Any]:
    mods = {}
    for info in pkgutil.iter_modules(__path__):
        if info.name.startswith("_"):
            continue
        mod = importlib.import_module(f"{__name__}.{info.name}")
        if hasattr(mod, "NAME") and hasattr(mod, "run"):
            mods[mod.NAME] = mod
    return mods


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one line, exit 2, no usage dump
        sys.stderr.write(f"acmpc: error: {message}\n")
        raise SystemExit(2)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every discovered subcommand."""
    parser = _Parser(prog="acmpc", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    for name, mod in sorted(_commands().items()):
        p = sub.add_parser(name, help=getattr(mod, "HELP", ""),
                           description=getattr(mod, "HELP", ""))
        p.add_argument("--json", action="store_true",
                       help="print exactly one JSON object on stdout")
        mod.add_arguments(p)
        p.set_defaults(_module=mod)
    return parser


def _print_text(result: dict[str, Any]) -> None:
    for key, value in result.items():
        if isinstance(value, list) and len(value) > 8:
            value = f"[{len(value)} values]"
        print(f"{key}: {value}")


def main(argv: list[str] | None = None) -> int:
    """Entry point; returns the process exit code."""
    args = build_parser().parse_args(argv)
    try:
        result = args._module.run(args)
    except ACMPCError as exc:
        sys.stderr.write(f"acmpc {args.command}: error: {exc}\n")
        return 2
    except KeyboardInterrupt:
        return 130
    result = to_jsonable(result)
    if args.json:
        sys.stdout.write(json.dumps(result) + "\n")
    elif hasattr(args._module, "format_text"):
        args._module.format_text(result)
    else:
        _print_text(result)
    return 0
