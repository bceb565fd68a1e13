"""What the commands share: reading flight files and scenarios, checking method names, the
progress bar, a campaign's output files.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import sys
import warnings
from collections.abc import Callable, Iterator, Sequence
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING

from firefly_vlp.errors import InputError
from firefly_vlp.localize import METHODS, get_localizer
from firefly_vlp.log import DataWarning, FlightLog

# Imported where a command needs them (scipy, pandas and the simulator are most of the start-up
# time, and ``firefly --version`` or ``firefly locate`` needs only some of them).
if TYPE_CHECKING:
    from firefly_vlp.analysis.calibrate import Calibration
    from firefly_vlp.analysis.evaluate import CampaignResult
    from firefly_vlp.simulate.scenario import Scenario


def campaign_texts(result: CampaignResult, title: str) -> dict[str, str]:
    """``table.md``, ``summary.csv`` and ``flights.csv`` of a campaign, by file name."""
    from firefly_vlp.analysis.evaluate import campaign_csv_texts, markdown_table

    return {"table.md": f"# {title}\n\n" + markdown_table(result), **campaign_csv_texts(result)}


def write_campaign(result: CampaignResult, folder: Path, title: str, *, force: bool = False) -> list[Path]:
    """Write ``table.md``, ``summary.csv`` and ``flights.csv`` as the folder ``folder``, whole
    (the output policy of :mod:`firefly_vlp.io.outputs`)."""
    from firefly_vlp.io.outputs import staged_folder

    texts = campaign_texts(result, title)
    with staged_folder(folder, force=force) as tmp:
        for name, text in texts.items():
            (tmp / name).write_text(text, encoding="utf-8")
    return [folder / name for name in texts]


def _same_file(a: Path, b: Path) -> bool:
    try:
        return os.path.samefile(a, b)
    except OSError:
        return a.resolve() == b.resolve()


def load_flights(paths: Sequence[str], args: argparse.Namespace | None = None) -> list[FlightLog]:
    """The flights, through the command's ``--mapping`` and ``--mocap`` (printing the alignment);
    each file once, and flights of one name get a suffix (with a warning) so that tables and
    reports tell them apart."""
    from firefly_vlp.io import load_mapping, open_flight
    from firefly_vlp.io.firefly_mat import reading_mat_files

    for i, a in enumerate(paths):
        for b in paths[:i]:
            if _same_file(Path(a), Path(b)):
                raise InputError(f"{a}: given twice (as {b} too); give each flight once")
    mapping = load_mapping(args.mapping) if args is not None and args.mapping else None
    mocap = getattr(args, "mocap", None)
    if mocap is not None and len(paths) != 1:
        raise InputError(
            f"--mocap {mocap}: gives the truth of one flight, but {len(paths)} flights are given"
        )
    logs = []
    with reading_mat_files():  # one reader child for every MATLAB file, not one each
        for path in paths:
            loaded = open_flight(path, mapping=mapping, mocap=mocap)
            if loaded.alignment is not None and not getattr(args, "quiet", False):
                print(loaded.alignment.describe())
            logs.append(loaded.log)
    return _unique_names(paths, logs)


def _unique_names(paths: Sequence[str], logs: list[FlightLog]) -> list[FlightLog]:
    names = [log.name for log in logs]
    taken = set(names)
    seen: dict[str, int] = {}
    out = []
    for path, log in zip(paths, logs, strict=True):
        if names.count(log.name) == 1:
            out.append(log)
            continue
        k = seen.get(log.name, 0)
        new = log.name
        while new in taken:
            k += 1
            new = f"{log.name}-{k}"
        seen[log.name] = k
        taken.add(new)
        warnings.warn(
            f"{path}: another flight is named {log.name!r} too; this one is {new!r}",
            DataWarning,
            stacklevel=3,
        )
        out.append(replace(log, name=new))
    return out


def scenario_inputs(name_or_path: str | None, scenario: Scenario | None = None) -> list[str | Path | None]:
    """The files a scenario reads (its file, its trajectory file): never outputs."""
    from firefly_vlp.simulate.scenario import SCENARIOS

    if name_or_path is None or name_or_path in SCENARIOS:
        return []
    return [name_or_path, None if scenario is None else scenario.trajectory_file]


#: Output names that look like one of the inputs, not a canonical flight folder.
INPUT_SUFFIXES = (".mat", ".csv", ".npy", ".toml", ".bin", ".log")


def check_methods(methods: Sequence[str]) -> list[str]:
    """The methods named by ``--method`` values: each a name, a comma list, or ``all`` (every
    registered method, in the registry's order); duplicates dropped, order kept."""
    names: list[str] = []
    for value in methods:
        for name in (part.strip() for part in value.split(",")):
            if not name:
                raise InputError(f"--method {value!r}: empty method name")
            names += list(METHODS) if name == "all" else [name]
    for m in names:
        get_localizer(m)  # raises a one-line InputError for an unknown name
    return list(dict.fromkeys(names))


def calibration_option(value: str | None) -> Calibration | str | None:
    from firefly_vlp.analysis.calibration_file import read_calibration
    from firefly_vlp.analysis.evaluate import LEAVE_ONE_OUT_MODES, LEAVE_ONE_OUT_NAMES

    if value is None:
        return None
    if value in LEAVE_ONE_OUT_NAMES:
        return LEAVE_ONE_OUT_NAMES[value]
    if value in LEAVE_ONE_OUT_MODES:
        return value
    return read_calibration(value)


def silent(*_args: object, **_kwargs: object) -> None:
    """``print`` under --quiet: nothing on stdout (errors and warnings still go to stderr)."""


@contextlib.contextmanager
def progress_bar(total: int, quiet: bool, what: str) -> Iterator[Callable[[str], None] | None]:
    """A progress bar on stderr for ``total`` steps, or None when quiet or not on a terminal."""
    if quiet or not sys.stderr.isatty() or total < 2:
        yield None
        return
    from tqdm import tqdm

    with tqdm(total=total, desc=what, unit="step", file=sys.stderr, leave=False) as bar:

        def step(label: str) -> None:
            bar.set_postfix_str(label, refresh=False)
            bar.update()

        yield step


def model_log_std(calibration_path: str | None, testbed_log_std: float) -> tuple[tuple[float, ...], str]:
    """The estimators' model error for ``bounds``: the per-LED residual spread of a calibration
    file's fit, or the spread the estimators assume (the testbed's ``noise.log_std``)."""
    from firefly_vlp.analysis.calibration_file import read_calibration

    if calibration_path is None:
        return (testbed_log_std,), f"the estimators' assumed log-power spread {testbed_log_std:g} (every LED)"
    calibration = read_calibration(calibration_path)
    if not calibration.fit:
        raise InputError(f"{calibration_path}: no [[fit]] tables (fit quality); rerun `firefly calibrate`")
    spreads = tuple(f.residual_log_spread for f in calibration.fit)
    return spreads, f"the calibrated residual log-power spread of {calibration_path}"


def default_flights_dir() -> Path:
    """Where the real Firefly logs are looked for: ``FIREFLY_FLIGHTS_DIR`` or ../shared/…"""
    return Path(os.environ.get("FIREFLY_FLIGHTS_DIR", "../shared/data/firefly-flights"))
