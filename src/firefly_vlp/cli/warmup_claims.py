"""Who compiles which entry of a warm-up's list: the command, or one of its children.

One byte per entry of the command's list (:func:`.warmup_kernels.order`), then the last entry
the command has reached, in a file that is nowhere on disk (Linux ``memfd``; elsewhere a
temporary file in numba's cache folder, unlinked at once), shared by the command and its
children (the same descriptor, ``pass_fds``) and read and written under a POSIX record lock
(``lockf``: held per process, so it excludes the command's children from one another although
they share one open file).

- The command marks each entry it reaches (:meth:`Claims.reach`): it will compile it.  If a
  child is compiling it, the command waits for that child's cache file instead of compiling it
  a second time.
- A child takes the last entry that nobody has taken, beyond the last one the command has
  reached (:meth:`Claims.take`), and marks it done when numba has cached it
  (:meth:`Claims.done`).  When nothing is left beyond the command, the child ends: no entry is
  compiled twice.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import struct
import tempfile
import time
from collections.abc import Callable, Iterator
from pathlib import Path

FREE, CHILD, DONE, COMMAND = b"\0", b"c", b"d", b"p"
#: After the states: the last entry the command has reached.
_REACHED = struct.Struct("<q")
#: How long the command waits at most for a child's entry (it compiles it itself after).
WAIT_S = 120.0
#: How often the command looks whether a child's entry is done.
POLL_S = 0.005


class Claims:
    """The entries' states, shared through the open file ``fd`` of ``size`` bytes."""

    def __init__(self, fd: int, size: int) -> None:
        self.fd = fd
        self.size = size

    @classmethod
    def create(cls, size: int, folder: Path) -> Claims:
        """A new all-free file of ``size`` entries (in memory, or unlinked in ``folder``)."""
        try:
            fd = os.memfd_create("firefly-warmup")
        except (AttributeError, OSError):  # not on Linux
            folder.mkdir(parents=True, exist_ok=True)
            with tempfile.TemporaryFile(dir=folder) as file:  # unlinked at once where it can be
                fd = os.dup(file.fileno())
        os.pwrite(fd, FREE * size + _REACHED.pack(-1), 0)
        return cls(fd, size)

    def close(self) -> None:
        with contextlib.suppress(OSError):
            os.close(self.fd)

    @contextlib.contextmanager
    def locked(self) -> Iterator[None]:
        """The lock (this process against the others)."""
        fcntl.lockf(self.fd, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.lockf(self.fd, fcntl.LOCK_UN)

    def states(self) -> bytes:
        """One state per entry: free, a child's, done (by a child), the command's."""
        return os.pread(self.fd, self.size, 0)

    def reached(self) -> int:
        """The last entry the command has reached (-1: none yet)."""
        return int(_REACHED.unpack(os.pread(self.fd, _REACHED.size, self.size))[0])

    def _set(self, index: int, state: bytes) -> None:
        os.pwrite(self.fd, state, index)

    def reach(self, index: int, helping: Callable[[], bool]) -> None:
        """(The command, at its first call of entry ``index``.)  Mark it; if a child compiles
        it, return once that child is done, or no longer ``helping`` (it ended or is starved), or after
        :data:`WAIT_S`."""
        deadline = time.monotonic() + WAIT_S
        while True:
            with self.locked():
                state = self.states()[index : index + 1]
                if state == FREE:
                    self._set(index, COMMAND)
                if index > self.reached():
                    os.pwrite(self.fd, _REACHED.pack(index), self.size)
            if state != CHILD or not helping() or time.monotonic() > deadline:
                return
            time.sleep(POLL_S)

    def take(self) -> int | None:
        """(A child.)  The last free entry beyond the last the command has reached, marked as
        this child's; None when there is none."""
        with self.locked():
            index = self.states().rfind(FREE, self.reached() + 1)
            if index < 0:
                return None
            self._set(index, CHILD)
            return index

    def done(self, index: int) -> None:
        """(A child.)  Entry ``index`` is cached (or could not be compiled: the command will)."""
        with self.locked():
            self._set(index, DONE)
