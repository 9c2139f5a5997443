"""
The ``kasumi`` command line
===========================

One entry point, :func:`main`, with sub-commands registered by their own
modules (each exposes ``add_parser(subparsers)`` and sets ``func`` on its
parser). Every sub-command returns a JSON-able dict; the dispatcher prints it
(``--json``) or a short human summary, and turns Kasumi errors into a one-line
reason on stderr plus an exit code:

- 0: success;
- 2: bad input (unreadable file, bad option, value out of range);
- 3: the estimate or render is impossible from this input;
- 1: an unexpected internal error (a bug), also as one line
  (``KASUMI_DEBUG=1`` shows the traceback).

A result's ``warnings`` (kept in the JSON too) are written to stderr, one
``kasumi COMMAND: warning: ...`` line each, whatever the output format.

A cold start pays only for the sub-command it runs: :func:`build_parser` given the
command line registers that sub-command from its module and every other one from
:data:`SUBCOMMANDS` alone (its name and one-line help), so ``kasumi --help`` and an
unknown command's error list them all without importing them. :func:`console` (the
``kasumi`` script and ``python -m core``) leaves the interpreter's exit without its
garbage collections over numpy's and OpenCV's objects (see its docstring).
"""

from __future__ import annotations

import argparse
import gc
import importlib
import json
import math
import os
import sys
import warnings
from typing import Any, NoReturn

from ..errors import EXIT_BAD_INPUT, EXIT_INTERNAL_ERROR, EXIT_INTERRUPTED, KasumiError, one_line
from ..threads import THREAD_VARIABLES

for _name in THREAD_VARIABLES:  # one thread unless the user set them, before numpy first loads (lazily, below)
    os.environ.setdefault(_name, "1")  # Kasumi is never BLAS-bound; idle BLAS threads spin on cores a pool needs

__all__ = ["SUBCOMMANDS", "SUBCOMMAND_MODULES", "Parser", "build_parser", "console", "dumps", "main", "number"]

SUBCOMMANDS: dict[str, tuple[str, str]] = {
    "estimate": ("estimate", "estimate the atmospheric turbidity T from an upward fisheye sky photo"),
    "estimate-sequence": (
        "sequence",
        "estimate T for every photo of a sky sequence (a folder or sky_####.jpg), smoothed with each sigma",
    ),
    "attenuation": ("attenuation", "spectral attenuation Gamma (r, g, b) for a turbidity and a distance"),
    "composite": ("composite", "apply spectral aerial perspective to a Blender render and composite it over a photo"),
    "calibrate-response": (
        "calibrate",
        "recover a camera's response curve from an exposure bracket (JSON for --response)",
    ),
    "farm": ("farm", "write and check an Open Job Description job bundle (Deadline Cloud, openjd run)"),
}
"""Sub-command name -> (the module of :mod:`core.cli` that registers it, its one-line help), in
``--help``'s order. Each module's ``add_parser`` takes its help from here."""

SUBCOMMAND_MODULES = tuple(dict.fromkeys(module for module, _help in SUBCOMMANDS.values()))
"""Modules of :mod:`core.cli` that register a sub-command each (all of them ship; the benchmarks
live outside the package, in the repository's ``benchmarks/``)."""


def number(text: str) -> float:
    """argparse ``type=`` for a float with a one-line message ("'x' is not a number")."""
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None


class Parser(argparse.ArgumentParser):
    """argparse with a one-line error (exit 2) instead of usage + error."""

    def error(self, message: str) -> NoReturn:
        from ..options import argparse_message

        sys.stderr.write(f"{self.prog}: error: {argparse_message(message)} (see '{self.prog} --help')\n")
        raise SystemExit(EXIT_BAD_INPUT)


def build_parser(argv: list[str] | None = None) -> argparse.ArgumentParser:
    """The ``kasumi`` parser: every sub-command registered by its module, or, given the command line
    ``argv``, only the one it names (the others by their name and help, which is all ``--help`` and
    argparse's errors show of them, so a cold start imports no other sub-command's module)."""
    from .. import __version__

    parser = Parser(
        prog="kasumi",
        description="Turbidity estimation from fisheye sky photos and spectral aerial perspective.",
    )
    parser.add_argument("--version", action="version", version=f"kasumi {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=Parser)
    sub.required = True
    wanted = None if argv is None else next((a for a in argv if not a.startswith("-")), "")
    for name, (module, help_line) in SUBCOMMANDS.items():
        if wanted is None or name == wanted:
            importlib.import_module(f".{module}", __package__).add_parser(sub)
        else:
            sub.add_parser(name, help=help_line)
    return parser


def _json_default(obj: object) -> object:
    try:
        import numpy as np

        if isinstance(obj, np.generic):
            return obj.item()
        if isinstance(obj, np.ndarray):
            return obj.tolist()
    except ImportError:  # pragma: no cover
        pass
    raise TypeError(f"not JSON serialisable: {type(obj).__name__}")


def _clean(obj: object) -> object:
    """Replace non-finite floats by None so the JSON stays standard."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: _clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_clean(v) for v in obj]
    return obj


def dumps(result: dict[str, Any]) -> str:
    """Standard JSON (no NaN/Infinity tokens) of a result dict."""
    return json.dumps(_clean(json.loads(json.dumps(result, default=_json_default))), allow_nan=False)


def main(argv: list[str] | None = None) -> int:
    """Run the ``kasumi`` command line; returns the exit code."""
    warnings.filterwarnings("ignore", message=".*Matplotlib.*")
    argv = sys.argv[1:] if argv is None else list(argv)
    parser = build_parser(argv)
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # --help, --version (0) or a bad option (2, one line already written)
        return exc.code if isinstance(exc.code, int) else EXIT_BAD_INPUT
    try:
        from ..options import check_parsed

        check_parsed(args)  # what argparse let through unchecked
        result = args.func(args)
    except KasumiError as exc:
        sys.stderr.write(f"kasumi {args.command}: error: {one_line(exc)}\n")
        return exc.exit_code
    except KeyboardInterrupt:
        sys.stderr.write("kasumi: interrupted\n")
        return EXIT_INTERRUPTED
    except MemoryError:
        sys.stderr.write(f"kasumi {args.command}: error: out of memory; use a smaller image\n")
        return EXIT_BAD_INPUT
    except Exception as exc:  # a bug, not the user's input: still one line, exit 1
        if os.environ.get("KASUMI_DEBUG"):
            raise
        msg = one_line(exc, "")
        sys.stderr.write(
            f"kasumi {args.command}: internal error: {type(exc).__name__}: {msg} "
            "(a bug; please report it with KASUMI_DEBUG=1 set for the traceback)\n"
        )
        return EXIT_INTERNAL_ERROR
    if isinstance(result, int):
        return result
    for w in (result or {}).get("warnings", []) if isinstance(result, dict) else []:
        sys.stderr.write(f"kasumi {args.command}: warning: {w}\n")  # stdout stays the result alone
    if result is None:
        return 0
    if getattr(args, "json", False):
        sys.stdout.write(dumps(result) + "\n")
    else:
        summary = getattr(args, "summary", None)
        sys.stdout.write((summary(result) if summary else dumps(result)) + "\n")
    return 0


def console() -> int:
    """The ``kasumi`` console script and ``python -m core``: :func:`main` on ``sys.argv``, its exit code.

    Then the objects still alive are moved out of the garbage collector's reach (:func:`gc.freeze`),
    because the interpreter's exit runs full collections over all of them (numpy's and OpenCV's tens of
    thousands) only to free memory the process gives back anyway: 50-100 ms of a cold command's wall time
    on a busy machine. Everything else about the exit stays as it was: the output is flushed, ``atexit``
    handlers and temporary-file clean-ups run, modules are cleared and threads joined. In-process callers
    of :func:`main` (tests, scripts) keep their collector untouched.
    """
    code = main()
    gc.freeze()
    return code
