"""The ``rdkit-dance`` command line: a thin layer over the Python API.

Every command's parser and handler lives in this subpackage, one module per group of
commands; the domain modules hold no argparse. Each handler reads its arguments, calls the
public API and prints the result:

=================  ======================================================================
:mod:`.args`       argparse types every command shares (numbers, paths, outputs)
:mod:`.beats`      ``beats``, and the beat-tracking options every command that reads music
                   shares (:func:`~.beats.add_beat_options`)
:mod:`.generate`   ``demo``, ``generate``, ``render``
:mod:`.corpus`     ``synth``, ``aist-corpus``, ``bvh-corpus`` (corpus folders)
:mod:`.graph`      ``graph build | summary | walk | recovery``
:mod:`.train`      ``train tokenizer | style | interpolator | all``
:mod:`.evaluate`   ``evaluate``
:mod:`.tables`     ``tables``
:mod:`.studio`     ``studio`` (the dance studio in the browser)
:mod:`.course`     ``course init | check`` (the lessons as an nbgrader course)
=================  ======================================================================

Bad input gets a one-line message and a non-zero exit (2), never a traceback; ``--debug``
shows the traceback for bug reports. Building the parser imports no torch, librosa, pyvista
or matplotlib: the handlers import what they need when they run.
"""
from __future__ import annotations

import argparse
import os
import sys

from ..errors import RenderingUnavailable

__all__ = ["main", "run", "build_parser"]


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
    from .. import __version__
    parser = _Parser(
        prog="rdkit-dance",
        description="Music to 3D dance with the Rhythm Dancer method.")
    parser.add_argument("--version", action="version", version=f"rdkit-dance {__version__}")
    parser.add_argument("--debug", action="store_true", help="show tracebacks on errors")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    from . import beats, corpus, course, evaluate, generate, graph, studio, tables, train
    # In the order they appear in ``--help``.
    for add in (generate.add_commands, corpus.add_synth, beats.add_commands,
                evaluate.add_commands, graph.add_commands, train.add_commands,
                corpus.add_corpus_folders, tables.add_commands, course.add_commands,
                studio.add_commands):
        add(sub)
    return parser


# Errors that mean "bad input", reported in one line, and a machine that cannot do what was
# asked (no off-screen OpenGL for a video: a RuntimeError, not an input error, but the user's
# to fix with a package, so also one line). Anything else is a bug: traceback.
_USER_ERRORS = (ValueError, OSError, KeyError, LookupError, RenderingUnavailable)


def _one_line(message: str) -> str:
    """A message that lists problems on several lines ("2 problems:" then "- ..." lines), as
    one line: ``2 problems: first; second``."""
    out = ""
    for line in message.splitlines():
        line = line.strip().removeprefix("- ").strip()
        if line:
            out += line if not out else (" " if out.endswith(":") else "; ") + line
    return out


#: Set by :func:`main` for a command that declares ``quick_exit`` (``demo``, ``generate``,
#: ``render``): :func:`run` then ends the process without the interpreter's teardown.
_quick_exit = False


def main(argv: list[str] | None = None) -> int:
    """Run ``rdkit-dance`` with ``argv`` (default ``sys.argv[1:]``); returns the exit status.

    0 on success, 2 on bad input or a machine that cannot render a requested video (one line
    on stderr), 130 on Ctrl-C, 141 when the reader of the output went away; argparse's own
    refusals exit 2 through ``SystemExit``.
    """
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 0
    prog = getattr(args, "cli_prog", f"rdkit-dance {args.command}")
    global _quick_exit
    _quick_exit = bool(getattr(args, "quick_exit", False))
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




def run() -> None:
    """The ``rdkit-dance`` program (and ``python -m rdkit_dance.cli``): :func:`main`, then exit.

    After ``demo``, ``generate`` or ``render``, every file the command made is written,
    renamed and closed, and the rendering probe has been read; what is left is the
    interpreter's teardown of torch's and vtk's modules, 0.7-1.0 s on 2 cores (measured:
    ``python -c "import torch"`` spends about 1 s after its last line; docs/benchmarks.md,
    "Seconds to the first video"). Those commands skip it: stdout and stderr are flushed and
    the process ends with ``os._exit`` and the command's exit status. Every other command
    (training, the studio, the course tools) exits normally, so its ``atexit`` clean-ups run.
    ``main(argv)`` itself never exits: tests and notebooks call it in-process.
    """
    rc = main()
    if _quick_exit:
        for stream in (sys.stdout, sys.stderr):
            try:
                stream.flush()
            except (OSError, ValueError):  # a closed or vanished reader: nothing to flush
                pass
        os._exit(rc)
    sys.exit(rc)
