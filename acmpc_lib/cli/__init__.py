"""The ``acmpc`` command line (also ``python -m acmpc_lib``).

Each subcommand lives in its own module of this package and defines::

    NAME = "oned"                       # the subcommand
    HELP = "one line of help"
    def add_arguments(parser): ...      # its own flags (``--json`` is added for you)
    def validate(args): ...             # optional: checks across options, before any work
    def run(args) -> dict: ...          # does the work, returns a JSON-able dict

Modules are discovered automatically. With ``--json`` the command prints exactly one JSON
object on stdout; without it a short human-readable summary. Every option is checked while
parsing (the shared ``type=`` functions of :mod:`acmpc_lib.cli.validation`), then by the
module's ``validate``, before any work starts. Any :class:`~acmpc_lib.errors.ACMPCError`
becomes one line on stderr and exit code 2. A result number that is NaN or inf is an error,
never a silent ``null``; the only ``null`` numbers are undefined metrics, which carry a
``<name>_reason`` beside them. Anything else that escapes (a bug) is one line and exit 1.
"""

from __future__ import annotations

import argparse
import importlib
import json
import math
import pkgutil
import re
import sys
import warnings
from typing import Any

import numpy as np

from acmpc_lib.errors import ACMPCError, CompiledStoreWarning, FallbackWarning


def to_jsonable(obj: Any, path: str = "") -> Any:
    """Convert numpy arrays/scalars (and nested containers) to plain JSON types.

    A non-finite float raises :class:`~acmpc_lib.errors.ACMPCError` naming where it is
    (strict JSON has no NaN/inf, and a silent ``null`` would hide a failure); a metric with
    no finite value must be turned into ``None`` plus a ``<name>_reason`` before.
    """
    if isinstance(obj, dict):
        return {str(k): to_jsonable(v, f"{path}.{k}" if path else str(k))
                for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [to_jsonable(v, f"{path}[{i}]") for i, v in enumerate(obj)]
    if isinstance(obj, np.ndarray):
        return to_jsonable(obj.tolist(), path)
    if isinstance(obj, np.bool_ | bool):
        return bool(obj)
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, np.floating | float):
        v = float(obj)
        if not math.isfinite(v):
            raise ACMPCError(f"the result has a non-finite number ({v}) at '{path}'.",
                             hint="the computation diverged or was given extreme input; "
                             "please report it if the input was reasonable.")
        return v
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


#: a negative number in every form a user types (``-5``, ``-5.``, ``-.5``, ``-1e-3``,
#: ``-1E+2``, and ``-inf``/``-nan`` so the option's type rejects them by name): after an
#: option it is a value, never mistaken for an option (argparse knows ``-5`` and ``-0.5`` only)
NEGATIVE_NUMBER = re.compile(r"^-(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?$|^-(?:inf|infinity|nan)$",
                             re.IGNORECASE)


class _Parser(argparse.ArgumentParser):
    """One-line errors; negative numbers in every float form; no abbreviated options
    (``--noise`` is not ``--noise-sigma``: a typo must not pick an option silently)."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        kwargs["allow_abbrev"] = False
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = NEGATIVE_NUMBER

    def error(self, message: str) -> None:  # one line, exit 2, no usage dump
        # "argument --T: the value must be >= 2" -> "argument --T: T must be >= 2"
        m = re.match(r"argument (-{1,2}([\w-]+))[^:]*: the value ", message)
        if m:
            message = (f"argument {m.group(1)}: {m.group(2).replace('-', ' ')} "
                       f"{message[m.end():]}")
        sys.stderr.write(f"acmpc: error: {_one_line(message)}\n")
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


def _one_line(text: str) -> str:
    return " ".join(str(text).split())


#: the library's own warnings, printed by the CLI as one line each
LIBRARY_WARNINGS = (FallbackWarning, CompiledStoreWarning)


def _warning_formatter(command: str, default: Any) -> Any:
    """A ``warnings.formatwarning`` that writes the library's warnings as one line
    ``acmpc <command>: warning: <message>`` (no source line) and leaves others as they are.
    (Replacing the format, not ``showwarning``, keeps ``catch_warnings(record=True)`` of a
    caller recording them.)"""
    def fmt(message, category, filename, lineno, line=None):
        if issubclass(category, LIBRARY_WARNINGS):
            return f"acmpc {command}: warning: {_one_line(str(message))}\n"
        return default(message, category, filename, lineno, line)
    return fmt


def main(argv: list[str] | None = None) -> int:
    """Entry point; returns the process exit code (0 ok, 2 bad input or a library error,
    1 an unexpected internal error, 130 interrupted). Errors are one line on stderr."""
    try:
        args = build_parser().parse_args(argv)
    except SystemExit as exc:  # bad arguments (one line already printed) or --help
        return exc.code if isinstance(exc.code, int) else 2
    try:
        validate = getattr(args._module, "validate", None)
        if validate is not None:
            validate(args)
        default_format = warnings.formatwarning
        warnings.formatwarning = _warning_formatter(args.command, default_format)
        try:
            result = to_jsonable(args._module.run(args))
        finally:
            warnings.formatwarning = default_format
    except ACMPCError as exc:
        sys.stderr.write(f"acmpc {args.command}: error: {_one_line(exc)}\n")
        return 2
    except KeyboardInterrupt:
        return 130
    except MemoryError:
        sys.stderr.write(f"acmpc {args.command}: error: out of memory (a resource cap is "
                         "missing for this input; please report it)\n")
        return 1
    except Exception as exc:  # a bug: still one line, but not the "bad input" exit code
        sys.stderr.write(f"acmpc {args.command}: internal error: {type(exc).__name__}: "
                         f"{_one_line(exc)} (a bug; please report it with the command)\n")
        return 1
    if args.json:
        sys.stdout.write(json.dumps(result) + "\n")
    elif hasattr(args._module, "format_text"):
        args._module.format_text(result)
    else:
        _print_text(result)
    return 0
