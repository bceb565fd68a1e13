"""The ``firefly`` command's :func:`main`: parse, run one command, turn what goes wrong into exit codes.

The commands (:mod:`~firefly_vlp.cli.flights`, :mod:`~firefly_vlp.cli.simulate`,
:mod:`~firefly_vlp.cli.live`, :mod:`~firefly_vlp.cli.sweep`) are thin wrappers that parse, call
one library function, and write.  Bad input gives one line on stderr and exit status 2; nothing
is written in that case.  SIGTERM and SIGINT are raised where the process is, so that every
writer cleans up as on an error.
"""

from __future__ import annotations

import contextlib
import gc
import os
import signal
import sys
import warnings
from collections.abc import Iterator, Sequence

from firefly_vlp.cli.parser import build_parser
from firefly_vlp.errors import InputError
from firefly_vlp.log import DataWarning, TrailingRowsWarning


class _Terminated(Exception):
    """SIGTERM, raised where the process is so that every writer cleans up as on an error."""


def _on_sigterm(signum: int, frame: object) -> None:
    from firefly_vlp.io.outputs import interrupt_safely

    signal.signal(signal.SIGTERM, signal.SIG_IGN)  # a second one must not cut the clean-up short
    interrupt_safely(_Terminated())  # now, or once a rename or clean-up under way is done


def _on_sigint(signum: int, frame: object) -> None:
    from firefly_vlp.io.outputs import interrupt_safely

    interrupt_safely(KeyboardInterrupt())


@contextlib.contextmanager
def _signals_raise() -> Iterator[None]:
    """SIGTERM and SIGINT raise (through io.outputs, which holds them over its renames)."""
    try:
        previous = {
            signal.SIGTERM: signal.signal(signal.SIGTERM, _on_sigterm),
            signal.SIGINT: signal.signal(signal.SIGINT, _on_sigint),
        }
    except ValueError:  # not the main thread: signals cannot be caught here
        yield
        return
    try:
        yield
    finally:
        for number, handler in previous.items():
            signal.signal(number, handler)


def _say_warnings(caught: Sequence[warnings.WarningMessage], command: str) -> None:
    """Print the data warnings of a run on stderr, each text once.

    A table's trailing rows without a time stamp (the real logs end some tables with an all-NaN
    row) lose nothing: ``convert``, which writes the file without them, says so once per file;
    the other commands keep quiet about it.
    """
    seen: set[str] = set()
    for w in caught:
        if not issubclass(w.category, DataWarning):
            continue
        if issubclass(w.category, TrailingRowsWarning) and command != "convert":
            continue
        text = str(w.message)
        if text not in seen:
            seen.add(text)
            print(f"firefly: warning: {text}", file=sys.stderr)


def _quiet_broken_pipe() -> int:
    """The reader of our stdout has gone (``firefly evaluate … | head -1``): stop quietly.

    Further writes, and the interpreter's final flush, go to /dev/null instead of raising a
    second BrokenPipeError; the status is that of a process ended by SIGPIPE (128 + 13).
    """
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, sys.stdout.fileno())
    return 141


#: Allocations between the command's collections of cyclic garbage (Python's default: 700).  A
#: demo's heap (numba's, matplotlib's and pandas' objects) made its 628 collections 0.28 s of a
#: 7 s run, against 0.13 s at this threshold; its peak memory the same (349 MB).
GC_THRESHOLD = 10_000


@contextlib.contextmanager
def _fewer_collections() -> Iterator[None]:
    """Within the block, cyclic garbage collected every :data:`GC_THRESHOLD` allocations."""
    before = gc.get_threshold()
    gc.set_threshold(GC_THRESHOLD, *before[1:])
    try:
        yield
    finally:
        gc.set_threshold(*before)


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
        with _signals_raise(), _fewer_collections(), warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", DataWarning)
            status = int(args.func(args))
        _say_warnings(caught, args.command)
        sys.stdout.flush()  # a closed pipe shows here, not in the interpreter's last flush
        return status
    except InputError as exc:
        print(f"firefly: error: {exc}", file=sys.stderr)
        return 2
    except BrokenPipeError:
        return _quiet_broken_pipe()
    except KeyboardInterrupt:
        print("firefly: interrupted", file=sys.stderr)
        return 130
    except _Terminated:
        print("firefly: terminated", file=sys.stderr)
        return 128 + signal.SIGTERM
