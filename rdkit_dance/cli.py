"""The ``rdkit-dance`` command line: a thin layer over the Python API.

Each module that offers commands defines ``register_cli(subparsers)``, which adds its
sub-commands and sets ``func`` on them; this file only collects them. Every command is also a
function a notebook can call.

Bad input gets a one-line message and a non-zero exit (2), never a traceback; ``--debug``
shows the traceback for bug reports.
"""
from __future__ import annotations

import argparse
import importlib
import os
import sys

# Modules that add sub-commands, in the order they appear in ``--help``.
_COMMAND_MODULES = [
    "rdkit_dance.commands",
    "rdkit_dance.synth",
    "rdkit_dance.audio",
    "rdkit_dance.metrics",
    "rdkit_dance.graph",
    "rdkit_dance.train.cli",
    "rdkit_dance.datasets",
    "rdkit_dance.tables",
]


class _Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one line (``prog: error: message``), exit 2,
    like every other input error of the command line."""

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        # The deepest sub-command's defaults win, so after parsing ``cli_prog`` is the full
        # command ("rdkit-dance train tokenizer"), the name its runtime errors start with too.
        self.set_defaults(cli_prog=self.prog)

    def error(self, message: str):  # type: ignore[override]
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    from . import __version__
    parser = _Parser(
        prog="rdkit-dance",
        description="Music to 3D dance with the Rhythm Dancer method.")
    parser.add_argument("--version", action="version", version=f"rdkit-dance {__version__}")
    parser.add_argument("--debug", action="store_true", help="show tracebacks on errors")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for name in _COMMAND_MODULES:
        importlib.import_module(name).register_cli(sub)
    return parser


# Errors that mean "bad input", reported in one line. Anything else is a bug: traceback.
_USER_ERRORS = (ValueError, OSError, KeyError, LookupError)


def _one_line(message: str) -> str:
    """A message that lists problems on several lines ("2 problems:" then "- ..." lines), as
    one line: ``2 problems: first; second``."""
    out = ""
    for line in message.splitlines():
        line = line.strip().removeprefix("- ").strip()
        if line:
            out += line if not out else (" " if out.endswith(":") else "; ") + line
    return out


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 0
    prog = getattr(args, "cli_prog", f"rdkit-dance {args.command}")
    try:
        rc = args.func(args)
    except BrokenPipeError:
        # The reader went away (``rdkit-dance beats x.wav | head``): not an error of ours.
        # Point stdout at /dev/null so Python's exit flush does not complain, and say nothing.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 141
    except KeyboardInterrupt as exc:
        # A trainer's interrupt says where it saved and how to resume (train.loop.fit).
        detail = str(exc)
        print(f"{prog}: interrupted" + (f"; {detail}" if detail else ""), file=sys.stderr)
        return 130
    except _USER_ERRORS as exc:
        if args.debug:
            raise
        msg = exc.args[0] if isinstance(exc, KeyError) and exc.args else exc
        print(f"{prog}: error: {_one_line(str(msg))}", file=sys.stderr)
        return 2
    return int(rc or 0)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
