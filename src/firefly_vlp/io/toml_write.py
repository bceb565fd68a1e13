"""TOML text for the files we write (``flight.toml``, calibrations), arrays kept on one line.

``tomli_w`` puts every array element on a line of its own (``room_m = [`` then ``2.0,`` three
times); a testbed reads far better with ``room_m = [2.0, 2.0, 2.0]``.  :func:`dumps` writes
tables and arrays of tables as ``tomli_w`` does, and every array of plain values inline; an
array of arrays (a crosstalk matrix) gets one inline row per line.  Scalars, keys and strings
are formatted by ``tomli_w`` itself, so quoting and escapes are its own; the text parses back
(``tomllib``) to the table given.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import tomli_w

INDENT = "    "


def _scalar(value: Any) -> str:
    """One TOML value (not a table or array) as ``tomli_w`` writes it."""
    return tomli_w.dumps({"x": value}).removeprefix("x = ").rstrip("\n")


def _key(key: str) -> str:
    return tomli_w.dumps({key: 0}).rsplit(" = ", 1)[0]


def _is_array(value: Any) -> bool:
    return isinstance(value, Sequence) and not isinstance(value, str | bytes)


def _is_table_array(value: Any) -> bool:
    return _is_array(value) and len(value) > 0 and all(isinstance(v, Mapping) for v in value)


def _inline(value: Any) -> str:
    if isinstance(value, Mapping):
        return "{ " + ", ".join(f"{_key(k)} = {_inline(v)}" for k, v in value.items()) + " }"
    if _is_array(value):
        return "[" + ", ".join(_inline(v) for v in value) + "]"
    return _scalar(value)


def _value(value: Any) -> str:
    """An array of arrays one row per line; anything else inline."""
    if _is_array(value) and value and all(_is_array(v) for v in value):
        rows = "".join(f"{INDENT}{_inline(v)},\n" for v in value)
        return f"[\n{rows}]"
    return _inline(value)


def _table(table: Mapping[str, Any], path: tuple[str, ...], out: list[str]) -> None:
    plain = {k: v for k, v in table.items() if not isinstance(v, Mapping) and not _is_table_array(v)}
    out.extend(f"{_key(k)} = {_value(v)}\n" for k, v in plain.items())
    for k, v in table.items():
        name = ".".join(_key(p) for p in (*path, k))
        if isinstance(v, Mapping):
            out.append(f"\n[{name}]\n")
            _table(v, (*path, k), out)
        elif _is_table_array(v):
            for item in v:
                out.append(f"\n[[{name}]]\n")
                _table(item, (*path, k), out)


def dumps(table: Mapping[str, Any]) -> str:
    """``table`` as TOML text, arrays of values inline (see the module docstring)."""
    out: list[str] = []
    _table(table, (), out)
    return "".join(out).lstrip("\n")


__all__ = ["dumps"]
