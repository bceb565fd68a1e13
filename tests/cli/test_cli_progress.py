"""Progress bars: drawn on a terminal, absent with --quiet or when stderr is not a terminal."""

from __future__ import annotations

import io
import sys

import pytest

from firefly_vlp.cli.common import progress_bar


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_a_bar_is_drawn_on_a_terminal(monkeypatch: pytest.MonkeyPatch) -> None:
    terminal = _Terminal()
    monkeypatch.setattr(sys, "stderr", terminal)
    with progress_bar(3, quiet=False, what="evaluating") as step:
        assert step is not None
        for label in ("t1 firefly", "t1 pso", "t2 firefly"):
            step(label)
    drawn = terminal.getvalue()
    assert "evaluating" in drawn and "/3 " in drawn  # tqdm throttles redraws: at least the bar itself


@pytest.mark.parametrize("quiet, tty", [(True, True), (False, False)])
def test_no_bar_when_quiet_or_not_a_terminal(monkeypatch: pytest.MonkeyPatch, quiet: bool, tty: bool) -> None:
    stream = _Terminal() if tty else io.StringIO()
    monkeypatch.setattr(sys, "stderr", stream)
    with progress_bar(3, quiet=quiet, what="evaluating") as step:
        assert step is None
    assert stream.getvalue() == ""
