"""The output policy: every file and folder firefly-vlp writes goes through this module.

A user's files are sacred.  The rules, for every writer (the CLI's commands and the library's
``write_*`` functions alike):

1. **Only the output the user named is written.**  Nothing is created beside it but a hidden
   temporary sibling (``.NAME.tmp-XXXXXXXX``) that is renamed onto it at the end; parent folders
   are never created.  Names taken from files (a scenario's ``name``, a flight's) are checked with
   :func:`safe_name` before they become part of a path.
2. **Nothing is replaced without ``--force``** (``force=True``) but our own output: an empty
   folder, or a folder holding the marker :data:`OUTPUT_MARKER` whose manifest lists everything
   in it (a file the user added to it makes it theirs again), or a report of an older version
   (:data:`LEGACY_REPORT_MARKER`).  An output that grows as it runs (a resumable sweep's folder)
   lists, besides what it holds, patterns of what it adds (:func:`staged_folder`'s ``grows``).
   An existing file, a symbolic link (``--force`` replaces the link itself, never its target)
   and a folder of the user's are refused.  A file is never replaced by a folder nor a folder
   by a file, and a FIFO or device never, even with ``--force``.
3. **An input is never an output**: not the same path, not through a symbolic or hard link, not
   a folder holding an input, not a path inside an input folder, not the current folder or one
   of its parents.  Not even with ``--force``.
4. **Checked before any work starts**: :func:`check_output` raises the one-line
   :class:`~firefly_vlp.errors.InputError` (exit 2) before a command loads or computes anything;
   :func:`check_distinct_outputs` refuses two outputs of one command that overlap.
5. **Whole or not at all**, however the process ends that can be caught: files and folders are
   written to a temporary sibling and renamed into place; on any exception (an ``OSError`` such as
   a full disk or a name too long becomes an InputError naming the output, never the temporary),
   on SIGINT, or on SIGTERM (which ``firefly``'s ``main`` turns into an exception), the temporary
   goes and the target is as it was.  Renames and clean-up run with SIGINT and SIGTERM blocked.
6. **Permissions follow the umask**: files 0o666 & ~umask, folders 0o777 & ~umask.

API for a new writer (a command that writes, e.g. a sweep)::

    out = check_output(args.out, "folder", inputs=[*args.flights], force=args.force)
    ...                                     # the work
    with staged_folder(out, force=args.force) as tmp:
        (tmp / "table.csv").write_text(text)   # plain writes into the temporary folder

    write_file(path, text, force=force)     # one file, whole or not at all
"""

from __future__ import annotations

import contextlib
import fnmatch
import os
import shutil
import signal
import stat
import tempfile
import unicodedata
from collections.abc import Iterable, Iterator, Mapping
from pathlib import Path
from typing import Literal

from firefly_vlp.errors import InputError

#: The file in every folder firefly-vlp writes: a manifest of what it wrote there.
OUTPUT_MARKER = ".firefly-output"
#: The marker of reports written before :data:`OUTPUT_MARKER` existed (still recognised as ours).
LEGACY_REPORT_MARKER = ".firefly-report"
_MANIFEST_HEADER = "# written by firefly-vlp; the folder may be replaced by its next output. Contents:"
#: Starts a manifest line of a pattern of paths an output adds as it runs (see staged_folder).
_GROWS_PREFIX = "+ "
#: Characters a temporary sibling adds to an output's name (".NAME.tmp-" + 8 random).
_TEMP_NAME_EXTRA = 16
_BLOCKED = {signal.SIGINT, signal.SIGTERM}

Kind = Literal["file", "folder"]


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


_critical_depth = 0
_pending: list[BaseException] = []


def interrupt_safely(exc: BaseException) -> None:
    """For a signal handler: raise ``exc`` now, or, inside a rename or a clean-up of this
    module, as soon as it is done (``firefly``'s main routes SIGINT and SIGTERM here)."""
    if _critical_depth:
        _pending.append(exc)
        return
    raise exc


@contextlib.contextmanager
def _signals_blocked() -> Iterator[None]:
    """A critical section: SIGINT and SIGTERM held back until it ends.

    Blocking the signals in this thread is not enough (a process-directed signal goes to any
    thread that does not block it, a BLAS worker say, and Python then runs its handler here at
    once): the handlers that :func:`interrupt_safely` serves wait for the section's end too.
    """
    global _critical_depth
    old = signal.pthread_sigmask(signal.SIG_BLOCK, _BLOCKED) if hasattr(signal, "pthread_sigmask") else None
    _critical_depth += 1
    try:
        yield
    finally:
        _critical_depth -= 1
        if old is not None:
            signal.pthread_sigmask(signal.SIG_SETMASK, old)
    if not _critical_depth and _pending:
        raise _pending.pop()


def _strerror(exc: OSError) -> str:
    return exc.strerror or str(exc)


def safe_name(name: object, where: str) -> str:
    """``name`` if it can be one path component of an output, else an InputError naming ``where``.

    Refused: anything but a non-empty string, path separators, ``.`` and ``..``, a leading dot
    (a hidden file, or one of our temporaries), control characters, more than 200 bytes.
    """
    if not isinstance(name, str) or not name:
        raise InputError(f"{where}: expected a non-empty name, got {name!r}")
    problem = None
    if "/" in name or "\\" in name:
        problem = "has a path separator"
    elif name.startswith("."):
        problem = "starts with a dot"
    elif any(unicodedata.category(c) in ("Cc", "Cf", "Zl", "Zp") for c in name):
        problem = "has a control character"
    elif len(name.encode("utf-8", "surrogateescape")) > 200:
        problem = "is longer than 200 bytes"
    if problem:
        raise InputError(f"{where}: name {name!r} {problem}; it names files, so it must be a plain file name")
    return name


def _name_max(folder: Path) -> int:
    try:
        return os.pathconf(folder, "PC_NAME_MAX")
    except (OSError, ValueError, AttributeError):
        return 255


def _is_within(path: Path, folder: Path) -> bool:
    return path == folder or path.is_relative_to(folder)


def _manifest(folder: Path) -> list[str]:
    """Every path under ``folder`` (relative, POSIX), folders included, the marker excluded."""
    out = []
    for root, dirs, files in os.walk(folder):
        rel = Path(root).relative_to(folder)
        out += [(rel / d).as_posix() for d in dirs]
        out += [(rel / f).as_posix() for f in files if not (root == str(folder) and f == OUTPUT_MARKER)]
    return sorted(out)


def _foreign_entries(folder: Path) -> list[str] | None:
    """What ``folder`` holds that its manifest does not list; None if it has no manifest of ours."""
    marker = folder / OUTPUT_MARKER
    if marker.is_symlink() or not marker.is_file():
        return None
    try:
        lines = marker.read_text(encoding="utf-8").splitlines()
        present = _manifest(folder)
    except (OSError, UnicodeDecodeError):
        return None
    if not lines or lines[0] != _MANIFEST_HEADER:
        return None
    patterns = [line[len(_GROWS_PREFIX) :] for line in lines[1:] if line.startswith(_GROWS_PREFIX)]
    listed = {line for line in lines[1:] if not line.startswith(_GROWS_PREFIX)}
    return [p for p in present if p not in listed and not _grown(p, patterns)]


def _grown(path: str, patterns: Iterable[str]) -> bool:
    """Whether ``path`` (relative, POSIX) matches one of the patterns, component by component."""
    parts = path.split("/")
    return any(
        len(parts) == len(pattern_parts) and all(map(fnmatch.fnmatchcase, parts, pattern_parts))
        for pattern_parts in (pattern.split("/") for pattern in patterns)
    )


def is_our_output(folder: str | Path) -> bool:
    """True if ``folder`` is a folder firefly-vlp wrote and nobody has added to since (rule 2)."""
    folder = Path(folder)
    if folder.is_symlink() or not folder.is_dir():
        return False
    foreign = _foreign_entries(folder)
    if foreign is not None:
        return not foreign
    legacy = folder / LEGACY_REPORT_MARKER
    return legacy.is_file() and not legacy.is_symlink()


def _is_empty_folder(folder: Path) -> bool:
    try:
        return not any(folder.iterdir())
    except OSError:
        return False


def check_output(
    path: str | os.PathLike[str],
    kind: Kind,
    *,
    inputs: Iterable[str | os.PathLike[str] | None] = (),
    force: bool = False,
) -> Path:
    """``path`` as a Path if ``kind`` ("file" or "folder") may be written there (module rules
    1-4), else an InputError naming it; creates nothing.  ``inputs``: the paths the command
    reads (None entries are skipped)."""
    text = os.fspath(path)
    target = Path(text)
    if not text or "\0" in text:
        raise InputError(f"{text!r}: not a usable output name")
    name = target.name
    if name in ("", ".", ".."):
        raise InputError(f"{text}: names a folder that exists already (give the name of a new {kind})")
    absolute = Path(os.path.abspath(text))
    parent = absolute.parent
    if not parent.is_dir():
        where = "does not exist" if not os.path.lexists(parent) else "is not a folder"
        raise InputError(f"{text}: folder {target.parent} {where}")
    real_parent = parent.resolve()
    real = real_parent / name
    cwd = Path.cwd().resolve()
    if _is_within(cwd, real):
        raise InputError(f"{text}: is the current folder or one of its parents; give a new {kind}")
    name_max = _name_max(real_parent)
    if len(name.encode("utf-8", "surrogateescape")) + _TEMP_NAME_EXTRA > name_max:
        raise InputError(f"{text}: file name too long (at most {name_max - _TEMP_NAME_EXTRA} bytes here)")
    if len(os.fsencode(str(real))) + _TEMP_NAME_EXTRA >= 4096:
        raise InputError(f"{text}: path too long")
    if not os.access(real_parent, os.W_OK | os.X_OK):
        raise InputError(f"{text}: folder {target.parent} is not writable")
    linked = real.resolve() if real.is_symlink() else real
    for given in inputs:
        if given is None:
            continue
        source = Path(os.path.abspath(os.fspath(given)))
        if not os.path.lexists(source):
            continue
        real_source = source.resolve()
        same = False
        with contextlib.suppress(OSError):
            same = os.path.exists(real) and os.path.samefile(real, real_source)
        if same or real_source in (real, linked):
            raise InputError(f"{text}: is the input {os.fspath(given)}; not writing over an input")
        if _is_within(real_source, real) or _is_within(real_source, linked):
            raise InputError(f"{text}: holds the input {os.fspath(given)}; not replacing it")
        if real_source.is_dir() and (_is_within(real, real_source) or _is_within(linked, real_source)):
            raise InputError(f"{text}: is inside the input folder {os.fspath(given)}; not writing there")
    if not os.path.lexists(real):
        return target
    if real.is_symlink():
        if not force:
            raise InputError(
                f"{text}: is a symbolic link (to {os.readlink(real)}); not replacing it without "
                "--force (which replaces the link, not its target)"
            )
        return target
    mode = real.lstat().st_mode
    if kind == "file":
        if stat.S_ISDIR(mode):
            raise InputError(f"{text}: is a folder; give a file name")
        if not stat.S_ISREG(mode):
            raise InputError(f"{text}: exists and is not a regular file; not replacing it")
        if not force:
            raise InputError(f"{text}: already exists; not overwriting it without --force")
        return target
    if not stat.S_ISDIR(mode):
        raise InputError(f"{text}: exists and is not a folder; not replacing it")
    if not force and not _is_empty_folder(real) and not is_our_output(real):
        foreign = _foreign_entries(real)
        if foreign:
            raise InputError(
                f"{text}: holds {foreign[0]}{' and more' if len(foreign) > 1 else ''}, which "
                "firefly-vlp did not write; not overwriting the folder without --force"
            )
        raise InputError(
            f"{text}: folder exists and is not a firefly report or other firefly-vlp output; "
            "not overwriting it without --force"
        )
    return target


def check_distinct_outputs(outputs: Mapping[str, str | os.PathLike[str] | None]) -> None:
    """Refuse two outputs of one command (option -> path) that are the same or nested."""
    named = [(option, Path(os.path.abspath(os.fspath(p)))) for option, p in outputs.items() if p is not None]
    for i, (a, path_a) in enumerate(named):
        for b, path_b in named[i + 1 :]:
            if _is_within(path_a, path_b) or _is_within(path_b, path_a):
                raise InputError(f"{a} {outputs[a]} and {b} {outputs[b]} overlap; give two separate outputs")


def _remove(path: Path) -> None:
    if path.is_dir() and not path.is_symlink():
        shutil.rmtree(path, ignore_errors=True)
    else:
        with contextlib.suppress(OSError):
            path.unlink()


def write_file(path: str | os.PathLike[str], data: str | bytes, *, force: bool = False) -> Path:
    """Write ``data`` (text as UTF-8) to ``path`` whole or not at all (module rules 1-6)."""
    target = check_output(path, "file", force=force)
    raw = data.encode("utf-8") if isinstance(data, str) else data
    tmp: Path | None = None
    try:
        with _signals_blocked():
            fd, name = tempfile.mkstemp(prefix=f".{target.name}.tmp-", dir=target.parent)
            tmp = Path(name)
        with os.fdopen(fd, "wb") as f:
            os.fchmod(f.fileno(), 0o666 & ~_umask())
            f.write(raw)
        with _signals_blocked():
            os.replace(tmp, target)
            tmp = None
    except OSError as exc:
        raise InputError(f"{path}: cannot write it ({_strerror(exc)})") from None
    finally:
        if tmp is not None:
            with _signals_blocked():
                _remove(tmp)
    return target


@contextlib.contextmanager
def staged_folder(
    folder: str | os.PathLike[str],
    *,
    force: bool = False,
    inputs: Iterable[str | os.PathLike[str] | None] = (),
    grows: Iterable[str] = (),
) -> Iterator[Path]:
    """A temporary sibling of ``folder`` to fill; renamed onto ``folder`` when the block succeeds.

    ``folder`` is checked by :func:`check_output` (an existing folder of our own, or with
    ``force`` any folder, is swapped out only once the new one is complete; never an input).  The
    new folder gets the :data:`OUTPUT_MARKER` manifest.  ``grows``: patterns (relative POSIX
    paths, fnmatch within each component) of what the output adds once in place, which keep it
    ours (a resumable sweep's points).  On failure the temporary goes and ``folder`` is as it
    was; an OSError inside the block becomes an InputError naming ``folder``.
    """
    target = check_output(folder, "folder", force=force, inputs=inputs)
    grown = [_GROWS_PREFIX + pattern for pattern in grows]
    parent = target.parent
    tmp: Path | None = None
    try:
        with _signals_blocked():
            tmp = Path(tempfile.mkdtemp(prefix=f".{target.name}.tmp-", dir=parent))
        os.chmod(tmp, 0o777 & ~_umask())
        yield tmp
        (tmp / OUTPUT_MARKER).write_text(
            "\n".join([_MANIFEST_HEADER, *_manifest(tmp), *grown]) + "\n", encoding="utf-8"
        )
        with _signals_blocked():
            _swap_in(tmp, target)
            tmp = None
    except OSError as exc:
        raise InputError(f"{folder}: cannot write it ({_strerror(exc)})") from None
    except InputError as exc:  # from a writer inside: name the output, not the temporary
        if tmp is None or str(tmp) not in str(exc):
            raise
        raise InputError(str(exc).replace(str(tmp), str(target))) from None
    finally:
        if tmp is not None:
            with _signals_blocked():
                _remove(tmp)


def _swap_in(new: Path, target: Path) -> None:
    """Rename ``new`` onto ``target``; an existing target is moved aside first, then deleted."""
    if not os.path.lexists(target):
        os.replace(new, target)
        return
    aside = Path(tempfile.mkdtemp(prefix=f".{target.name}.old-", dir=target.parent))
    try:
        os.replace(target, aside / "old")
        try:
            os.replace(new, target)
        except OSError:
            os.replace(aside / "old", target)  # put it back
            raise
    finally:
        _remove(aside)


__all__ = [
    "LEGACY_REPORT_MARKER",
    "OUTPUT_MARKER",
    "check_distinct_outputs",
    "check_output",
    "interrupt_safely",
    "is_our_output",
    "safe_name",
    "staged_folder",
    "write_file",
]
