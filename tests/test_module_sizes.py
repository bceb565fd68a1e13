"""Issue 12's layout rule: no module of the package over 400 lines (a module that grows past it
holds more than one job and is split by job, as ``fusion/`` and ``report/`` were)."""

from __future__ import annotations

from pathlib import Path

import firefly_vlp

MAX_LINES = 400
PACKAGE = Path(firefly_vlp.__file__).resolve().parent


def _line_count(path: Path) -> int:
    """The file's lines (``wc -l``, and a last line without its newline counted too)."""
    return len(path.read_text(encoding="utf-8").splitlines())


def test_no_module_is_over_400_lines() -> None:
    modules = sorted(PACKAGE.rglob("*.py"))
    assert len(modules) > 100, PACKAGE  # the whole package, not an empty or wrong folder
    over = {str(p.relative_to(PACKAGE)): n for p in modules if (n := _line_count(p)) > MAX_LINES}
    assert not over, f"modules over {MAX_LINES} lines (split them by job): {over}"


def test_the_line_count_counts_every_line(tmp_path: Path) -> None:
    """The count the rule uses: 401 lines fail it, with or without the last newline."""
    long = tmp_path / "long.py"
    long.write_text("x = 1\n" * 401)
    assert _line_count(long) == 401 > MAX_LINES
    long.write_text("x = 1\n" * 400 + "x = 1")
    assert _line_count(long) == 401
    long.write_text("x = 1\n" * 400)
    assert _line_count(long) == MAX_LINES
