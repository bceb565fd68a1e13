"""The Firefly paper's published results on its eight real flights, to show beside ours.

The paper scores the same eight logs the same way (3D error while the true height exceeds
0.25 m; per flight mean, median, max, std; the table averages over flights), but offline: it
low-pass filters the received powers at 0.1 Hz with a zero-phase filter, which looks ahead in
time.  Every method of this package is causal.  The paper gives no evaluations or timings per
fix, and for the height error only a bound (Firefly below 14 cm) and an order (Indirect-H about
30 cm).
"""

from __future__ import annotations

from collections.abc import Sequence

#: What the paper's row is, in one phrase (shown with it).
SOURCE = "the paper (offline, zero-phase 0.1 Hz low-pass of the powers: it looks ahead)"

#: method -> (statistic -> metres), statistics as in ``CampaignResult.summary``.
RESULTS: dict[str, dict[str, float]] = {
    "firefly": {"mean_m": 0.2319, "median_m": 0.2362, "max_m": 0.4252, "std_m": 0.0964},
    "indirect-h": {"mean_m": 0.4001, "median_m": 0.4102, "max_m": 0.6898, "std_m": 0.1568},
    "pso": {"mean_m": 0.9454},
}
#: The paper's height errors, as it states them (text, not numbers).
HEIGHT_ERROR = {"firefly": "< 14", "indirect-h": "≈ 30"}
BASELINE = "indirect-h"


def reference_cells(method: str, baseline: str = BASELINE) -> list[str] | None:
    """The paper's row for ``method`` in the columns of :func:`evaluate.markdown_table`, or None.

    Cells the paper does not give are "—"; the improvement is computed from the paper's means.
    """
    row = RESULTS.get(method)
    if row is None:
        return None
    cells = [f"paper: {method}"]
    cells += [f"{100 * row[k]:.2f}" if k in row else "—" for k in ("mean_m", "median_m", "max_m", "std_m")]
    cells += [HEIGHT_ERROR.get(method, "—"), "—", "—"]
    base = RESULTS.get(baseline, {}).get("mean_m")
    cells.append("—" if base is None else f"{round(100 * (base - row['mean_m']) / base, 1) + 0.0:.1f} %")
    return cells


def with_reference_rows(markdown: str, methods: Sequence[str]) -> str:
    """A table of :func:`evaluate.markdown_table` with the paper's row under each of our rows."""
    lines = markdown.rstrip("\n").split("\n")
    out = lines[:2]
    for line in lines[2:]:
        out.append(line)
        name = line.strip("| ").split(" | ")[0]
        cells = reference_cells(name) if name in methods else None
        if cells is not None:
            out.append("| " + " | ".join(cells) + " |")
    return "\n".join(out) + "\n"


__all__ = ["BASELINE", "HEIGHT_ERROR", "RESULTS", "SOURCE", "reference_cells", "with_reference_rows"]
