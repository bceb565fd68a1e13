"""The ``firefly`` command: thin wrappers that parse, call one library function, and write.

Bad input gives one line on stderr and exit status 2; nothing is written in that case.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import signal
import sys
import textwrap
import warnings
from collections.abc import Callable, Iterator, Sequence
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from firefly_vlp import __version__
from firefly_vlp.errors import InputError
from firefly_vlp.localize import METHODS, get_localizer, is_causal
from firefly_vlp.localize.base import status_summary
from firefly_vlp.log import DataWarning, FlightLog, TrailingRowsWarning
from firefly_vlp.testbed import PRESETS, preset

# Imported where a command needs them (scipy, pandas and the simulator are most of the start-up
# time, and ``firefly --version`` or ``firefly locate`` needs only some of them).
if TYPE_CHECKING:
    from firefly_vlp.calibrate import Calibration
    from firefly_vlp.evaluate import CampaignResult
    from firefly_vlp.scenario import Scenario


EXAMPLES = """examples:
  firefly demo
  firefly locate logcurve_t1.mat --method firefly --out t1.csv
  firefly evaluate data/logcurve_t*.mat --method firefly --method indirect-h --out results/
  firefly convert logcurve_t1.mat t1-flight/
  firefly simulate --scenario paper --flights 8 --out sim/
  firefly calibrate logcurve_t1.mat logcurve_t2.mat --out cal.toml
  firefly evaluate data/logcurve_t*.mat --method fusion --method firefly --calibration loo
  firefly evaluate data/logcurve_t*.mat --method firefly --method indirect-h --report report/ --quiet
  firefly bounds --scenario paper --height 1.3 --out bounds/
  firefly evaluate --scenario paper --method firefly --method indirect-h --report sim-report/
"""


_NON_CAUSAL = [m for m in METHODS if not is_causal(get_localizer(m))]
NON_CAUSAL_NOTE = (
    f"({', '.join(_NON_CAUSAL)}: NOT causal, smoothing over the whole recorded flight, for offline "
    "analysis only)"
    if _NON_CAUSAL
    else ""
)


def campaign_texts(result: CampaignResult, title: str) -> dict[str, str]:
    """``table.md``, ``summary.csv`` and ``flights.csv`` of a campaign, by file name."""
    from firefly_vlp.evaluate import campaign_csv_texts, markdown_table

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


def _load_all(paths: Sequence[str], args: argparse.Namespace | None = None) -> list[FlightLog]:
    """The flights, through the command's ``--mapping`` and ``--mocap`` (printing the alignment);
    each file once, and flights of one name get a suffix (with a warning) so that tables and
    reports tell them apart."""
    from firefly_vlp.io import load_mapping, open_flight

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


def _scenario_inputs(name_or_path: str | None, scenario: Scenario | None = None) -> list[str | Path | None]:
    """The files a scenario reads (its file, its trajectory file): never outputs."""
    from firefly_vlp.scenario import SCENARIOS
    if name_or_path is None or name_or_path in SCENARIOS:
        return []
    return [name_or_path, None if scenario is None else scenario.trajectory_file]


#: Output names that look like one of the inputs, not a canonical flight folder.
INPUT_SUFFIXES = (".mat", ".csv", ".npy", ".toml", ".bin", ".log")


def _check_methods(methods: Sequence[str]) -> list[str]:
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


def cmd_convert(args: argparse.Namespace) -> int:
    from firefly_vlp.io import load_mapping, open_flight, write_flight
    from firefly_vlp.io.outputs import check_output

    out = Path(args.output)
    if out.suffix.lower() in INPUT_SUFFIXES:
        raise InputError(
            f"{out}: looks like an input file ({out.suffix}); convert writes a canonical flight folder, "
            "give it a folder name"
        )
    inputs = [args.input, getattr(args, "mapping", None), getattr(args, "mocap", None)]
    check_output(args.output, "folder", inputs=inputs, force=args.force)
    mapping = load_mapping(args.mapping) if args.mapping else None
    loaded = open_flight(args.input, mapping=mapping, mocap=args.mocap)
    if loaded.alignment is not None:
        print(loaded.alignment.describe())
    if loaded.unused_variables:
        names = loaded.unused_variables
        more = f" (+{len(names) - 8} more)" if len(names) > 8 else ""
        print(f"not in the mapping, not converted: {', '.join(names[:8])}{more}")
    log = loaded.log
    write_flight(log, args.output, force=args.force)
    counts = ", ".join(f"{len(s)} {name}" for name, s in log.streams.items())
    print(
        f"wrote {args.output} ({log.name}: {counts}; testbed {log.testbed.name}, {log.testbed.n_leds} LEDs)"
    )
    return 0


def _calibration(value: str | None) -> Calibration | str | None:
    from firefly_vlp.calibrate import read_calibration
    from firefly_vlp.evaluate import LEAVE_ONE_OUT

    if value is None:
        return None
    if value in ("loo", LEAVE_ONE_OUT):
        return LEAVE_ONE_OUT
    return read_calibration(value)


def cmd_calibrate(args: argparse.Namespace) -> int:
    from firefly_vlp.calibrate import fit_calibration, write_calibration
    from firefly_vlp.io.outputs import check_output

    out = check_output(args.out, "file", inputs=args.flights, force=args.force)
    logs = _load_all(args.flights, args)
    calibration = fit_calibration(logs, fit_order=not args.gain_only, quality=True)
    write_calibration(calibration, out, force=args.force)
    se_method = calibration.fit[0].se_method if calibration.fit else "none"
    print(
        f"per-LED fit on {len(logs)} flight(s), true height above 0.5 m; ± one standard error "
        f"({se_method}); spread: 1.4826·MAD of log(reading / model)"
    )
    for i, (g, m, f) in enumerate(
        zip(calibration.gains, calibration.lambertian_orders, calibration.fit, strict=True)
    ):
        order = f"{m:.2f}" if args.gain_only else f"{m:.2f} ± {f.order_se:.2f}"
        print(
            f"LED {i + 1}: gain {g:.3f} ± {g * f.gain_rel_se:.3f}, Lambertian order {order}, "
            f"residual spread {f.residual_log_spread:.3f} (log), {f.readings} readings"
        )
    for f in calibration.fit:
        if f.warning:
            print(f"firefly: warning: {f.warning}", file=sys.stderr)
    print(f"wrote {out} (fitted on {len(logs)} flight(s); fit quality in its [[fit]] tables)")
    return 0


def cmd_locate(args: argparse.Namespace) -> int:
    from firefly_vlp.evaluate import LEAVE_ONE_OUT, calibrated_logs
    from firefly_vlp.io import write_estimates
    from firefly_vlp.io.outputs import check_output

    if "," in args.method or args.method == "all":
        raise InputError(f"locate runs one method, got {args.method!r}; evaluate takes several")
    localizer = get_localizer(args.method)
    out = check_output(args.out, "file", inputs=[args.flight, args.calibration], force=args.force)
    calibration = _calibration(args.calibration)
    if calibration == LEAVE_ONE_OUT:
        raise InputError("locate takes a calibration file; leave-one-flight-out is an evaluate mode")
    log = calibrated_logs(_load_all([args.flight], args), calibration)[0]
    estimates = localizer.locate(log)
    write_estimates(estimates, out, force=args.force)
    # The statuses apart (localize.base): ok, degraded (a fix under a suspected fault), held, none.
    print(f"wrote {out}: {len(estimates)} estimates by {args.method} ({status_summary(estimates.status)})")
    if not is_causal(localizer):
        print(f"note: {args.method} is not causal: each estimate uses the whole flight (offline only)")
    return 0


def _silent(*_args: object, **_kwargs: object) -> None:
    """``print`` under --quiet: nothing on stdout (errors and warnings still go to stderr)."""


@contextlib.contextmanager
def _progress_bar(total: int, quiet: bool, what: str) -> Iterator[Callable[[str], None] | None]:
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


def cmd_evaluate(args: argparse.Namespace) -> int:
    from firefly_vlp.evaluate import (
        LEAVE_ONE_OUT,
        MIN_TRUE_HEIGHT_M,
        calibration_mode,
        evaluate,
        markdown_table,
    )
    from firefly_vlp.io.outputs import check_distinct_outputs, check_output
    from firefly_vlp.limits import check_seed
    from firefly_vlp.scenario import load_scenario

    say = _silent if args.quiet else print
    methods = _check_methods(args.method or ["firefly", "indirect-h"])
    if bool(args.flights) == bool(args.scenario):
        raise InputError("evaluate takes flights, or --scenario to simulate them, not both or neither")
    if args.seed is not None:
        check_seed("--seed", args.seed)
    scenario = load_scenario(args.scenario) if args.scenario else None
    calibration_file = None if args.calibration in (None, "loo", LEAVE_ONE_OUT) else args.calibration
    inputs = [*args.flights, calibration_file, *_scenario_inputs(args.scenario, scenario)]
    # Every output refused now, not after the evaluation.
    check_distinct_outputs({"--out": args.out, "--report": args.report})
    for folder in (args.out, args.report):
        if folder:
            check_output(folder, "folder", inputs=inputs, force=args.force)
    if args.report:
        from firefly_vlp.report import check_report_folder

        check_report_folder(args.report, force=args.force)
    calibration = _calibration(args.calibration)
    if scenario is not None:
        logs = scenario.simulate(seed=args.seed)
        seed = scenario.seed if args.seed is None else args.seed
        source = f"scenario {scenario.name}, {len(logs)} simulated flights, seed {seed}"
    else:
        logs = _load_all(args.flights, args)
        source = ", ".join(args.flights)
    with _progress_bar(len(logs) * len(methods), args.quiet, "evaluating") as progress:
        result = evaluate(logs, methods, calibration=calibration, progress=progress)
    mode = calibration_mode(calibration)
    causal = bool(result.summary["causal"].all())
    causality = "causal localizers" if causal else "causal localizers but those marked (non-causal)"
    say(f"{len(logs)} flight(s), {causality}, {mode}\n")
    say(markdown_table(result), end="")
    if args.out:
        written = write_campaign(result, Path(args.out), f"{len(logs)} flights, {mode}", force=args.force)
        say(f"\nwrote {', '.join(str(p) for p in written)}")
    if args.report:
        from firefly_vlp.report import write_report

        settings = {
            "flights": source,
            "methods": ", ".join(methods),
            "calibration": mode,
            "localizers": (
                "causal, default parameters"
                if result.summary["causal"].all()
                else "default parameters; causal but for those marked (non-causal)"
            ),
            "scoring": f"3D error while the true height exceeds {MIN_TRUE_HEIGHT_M:g} m",
            "firefly-vlp": __version__,
        }
        folder = write_report(
            list(result.logs), result.estimates, result, settings, Path(args.report), force=args.force
        )
        say(f"\nwrote report {folder / 'index.html'}")
    return 0


def _model_log_std(calibration_path: str | None, testbed_log_std: float) -> tuple[tuple[float, ...], str]:
    """The estimators' model error for ``bounds``: the per-LED residual spread of a calibration
    file's fit, or the spread the estimators assume (the testbed's ``noise.log_std``)."""
    from firefly_vlp.calibrate import read_calibration

    if calibration_path is None:
        return (testbed_log_std,), f"the estimators' assumed log-power spread {testbed_log_std:g} (every LED)"
    calibration = read_calibration(calibration_path)
    if not calibration.fit:
        raise InputError(f"{calibration_path}: no [[fit]] tables (fit quality); rerun `firefly calibrate`")
    spreads = tuple(f.residual_log_spread for f in calibration.fit)
    return spreads, f"the calibrated residual log-power spread of {calibration_path}"


def cmd_bounds(args: argparse.Namespace) -> int:
    from firefly_vlp.bounds import ReadingNoise, clipped_cells, crlb_map, height_ambiguity
    from firefly_vlp.io.outputs import check_output
    from firefly_vlp.report import bounds_summary, check_report_folder, write_bounds_report
    from firefly_vlp.scenario import load_scenario

    check_output(args.out, "folder", inputs=_scenario_inputs(args.scenario), force=args.force)
    if args.scenario is not None:
        # The light as it really radiates, and the noise the scenario's receiver chain adds.
        params = load_scenario(args.scenario).params
        testbed = params.true_testbed or params.testbed
        noise = ReadingNoise.from_chain(params.receiver, testbed)
        source = f"scenario {args.scenario}"
    else:
        testbed = preset(args.testbed)
        noise = ReadingNoise()
        source = f"testbed preset {args.testbed}"
    if args.ambient is not None:
        noise = replace(noise, ambient_irradiance_w_per_m2=args.ambient)
    spreads, spread_source = _model_log_std(args.calibration, testbed.noise.log_std)
    model_noise = replace(noise, model_log_std=spreads)
    check_report_folder(args.out, force=args.force)
    crlb = crlb_map(testbed, args.height, noise, grid_step_m=args.grid_step)
    model_crlb = crlb_map(testbed, args.height, model_noise, grid_step_m=args.grid_step)
    ambiguity = height_ambiguity(testbed, args.height, grid_step_m=args.grid_step)
    clipped = clipped_cells(testbed, crlb.x_m, crlb.y_m, crlb.height_m)
    settings = {
        "testbed": f"{testbed.name} ({source})",
        "height": f"{crlb.height_m:g} m",
        "grid step": f"{args.grid_step:g} m",
        "receiver": f"level (the photodiode facing straight {testbed.photodiode.facing})",
        "noise (receiver's limit)": noise.describe(),
        "noise (with model error)": f"{model_noise.describe()}; from {spread_source}",
        "firefly-vlp": __version__,
    }
    folder = write_bounds_report(
        crlb, ambiguity, settings, Path(args.out), clipped=clipped, model_crlb=model_crlb, force=args.force
    )
    print(f"receiver's limit, noise included: {noise.describe()}")
    print(
        f"with model error: log-power spread {', '.join(f'{v:.2f}' for v in spreads)}, from {spread_source}"
    )
    for key, value in bounds_summary(crlb, ambiguity, model_crlb).items():
        print(f"{key}: {value}")
    print(f"wrote {folder / 'index.html'}")
    return 0


def default_flights_dir() -> Path:
    """Where the real Firefly logs are looked for: ``FIREFLY_FLIGHTS_DIR`` or ../shared/…"""
    return Path(os.environ.get("FIREFLY_FLIGHTS_DIR", "../shared/data/firefly-flights"))


def cmd_simulate_onto(args: argparse.Namespace) -> int:
    """``simulate --onto FLIGHT``: light synthesised onto a real flight (firefly_vlp.onto)."""
    from firefly_vlp.io import write_flight
    from firefly_vlp.io.outputs import check_output
    from firefly_vlp.limits import check_seed
    from firefly_vlp.onto import placement_shift_m, simulate_onto
    from firefly_vlp.scenario import load_scenario

    if args.scenario is not None or args.flights is not None:
        raise InputError("simulate --onto takes --testbed, not --scenario or --flights")
    scenario = load_scenario(args.testbed or "firefly-logs")
    inputs = [args.onto, getattr(args, "mapping", None), getattr(args, "mocap", None)]
    inputs += _scenario_inputs(args.testbed)
    out = check_output(args.out, "folder", inputs=inputs, force=args.force)
    seed = scenario.seed if args.seed is None else check_seed("--seed", args.seed)
    (log,) = _load_all([args.onto], args)
    shift = placement_shift_m(log, scenario.params)
    onto = simulate_onto(log, scenario.params, np.random.default_rng(seed))
    write_flight(onto, out, force=args.force)
    assert onto.power is not None
    print(
        f"placed {log.name} over testbed {scenario.params.testbed.name} (moved by x {shift[0]:+.3f} m, "
        f"y {shift[1]:+.3f} m: its track's centre over the LEDs' centre, heights kept); synthesised "
        f"{len(onto.power)} power readings through scenario {scenario.name!r}'s receiver chain, seed {seed}; "
        f"kept {', '.join(n for n in onto.streams if n not in ('power', 'truth'))}; wrote {out}"
    )
    return 0


def cmd_simulate(args: argparse.Namespace) -> int:
    from firefly_vlp.io import write_flight
    from firefly_vlp.io.outputs import check_output, safe_name, staged_folder
    from firefly_vlp.limits import MAX_FLIGHTS, check_count, check_seed
    from firefly_vlp.scenario import load_scenario

    if args.onto is not None:
        return cmd_simulate_onto(args)
    if args.testbed is not None or args.scenario is None:
        raise InputError("simulate takes --scenario (or --onto FLIGHT with --testbed)")
    scenario = load_scenario(args.scenario)
    out = check_output(args.out, "folder", inputs=_scenario_inputs(args.scenario, scenario), force=args.force)
    if args.seed is not None:
        check_seed("--seed", args.seed)
    if args.flights is not None:
        check_count("--flights", args.flights, MAX_FLIGHTS)
    logs = scenario.simulate(flights=args.flights, seed=args.seed)
    with staged_folder(out, force=args.force) as tmp:
        for log in logs:
            write_flight(log, tmp / safe_name(log.name, f"scenario {scenario.name}: flight name"))
    print(f"wrote {len(logs)} simulated flight(s) of scenario {scenario.name!r} under {out}")
    return 0


#: Beside the simulated table: what the simulation leaves out.
SIMULATED_NOTE = (
    "Ideal LEDs: the simulated campaign flies the paper's testbed as the paper models it (Lambertian "
    "order 14, equal gains, no loss of the on-board FFT at 240 and 480 Hz). With such LEDs Firefly "
    "and Indirect-H come out close; the real LEDs are neither Lambertian nor equal, and on the real "
    "flights Firefly is far ahead. To simulate the real LEDs: firefly evaluate --scenario firefly-logs."
)
#: Beside the real-flight table: how the paper's rows differ from ours.
REAL_NOTE = (
    "Shaded rows are the paper's own table on the same eight flights, scored the same way but "
    "offline: it low-pass filters the powers at 0.1 Hz with a zero-phase filter, which looks ahead "
    "in time. Every method here is causal. The paper gives no evaluations or timings per fix, and "
    "its height errors only as a bound (Firefly) and an order (Indirect-H)."
)
#: Under both: what the columns mean.
COLUMNS_NOTE = (
    " evals/fix: forward-model evaluations per fix; µs/fix: wall time per fix on this machine; "
    "improvement: (B − A) / B of the mean error, B the baseline's."
)


def cmd_demo(args: argparse.Namespace) -> int:
    from firefly_vlp.evaluate import LEAVE_ONE_OUT, MIN_TRUE_HEIGHT_M, evaluate, markdown_table
    from firefly_vlp.io.outputs import check_output
    from firefly_vlp.limits import MAX_FLIGHTS, check_count, check_seed

    real_dir = default_flights_dir()
    real = sorted(real_dir.glob("logcurve_t*.mat")) if real_dir.is_dir() else []
    out = check_output(args.out, "folder", inputs=real, force=args.force)
    check_seed("--seed", args.seed)
    check_count("--flights", args.flights, MAX_FLIGHTS)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DataWarning)  # the logs' known trailing rows
        real_logs = _load_all([str(p) for p in real])  # a broken log stops the demo before any work
    from firefly_vlp.paper import with_reference_rows
    from firefly_vlp.report import CampaignPage, check_report_folder, write_campaigns_report
    from firefly_vlp.scenario import load_scenario

    check_report_folder(out, force=args.force)  # refuse now, not after the evaluation
    methods = [m for m in METHODS if is_causal(get_localizer(m))]  # the real-time methods
    scenario = load_scenario("paper")
    logs = scenario.simulate(flights=args.flights, seed=args.seed)
    print(
        f"Simulated the paper's campaign: {len(logs)} flights over the paper's testbed, through the "
        f"firmware-like receiver chain (scenario 'paper', seed {args.seed}), scored with "
        "leave-one-flight-out calibration as the real flights are\n"
    )
    with _progress_bar(len(logs) * len(methods), args.quiet, "simulated campaign") as progress:
        result = evaluate(logs, methods, calibration=LEAVE_ONE_OUT, progress=progress)
    print(markdown_table(result), end="")
    print(textwrap.fill(SIMULATED_NOTE, width=100))
    settings = {
        "calibration": "leave-one-flight-out (each flight calibrated on the others)",
        "localizers": "causal, default parameters",
        "scoring": f"3D error while the true height exceeds {MIN_TRUE_HEIGHT_M:g} m",
        "firefly-vlp": __version__,
    }
    pages = [
        CampaignPage(
            name="simulated",
            title=f"Simulated paper campaign ({len(logs)} flights, ideal LEDs)",
            result=result,
            settings={
                "flights": f"scenario paper, {len(logs)} simulated flights, seed {args.seed}",
                **settings,
            },
            note=SIMULATED_NOTE + COLUMNS_NOTE,
        )
    ]
    if real:
        print(
            f"\nReal Firefly flights found in {real_dir}: {len(real)} logs, "
            "leave-one-flight-out calibration; the paper's rows beside ours\n"
        )
        with _progress_bar(len(real_logs) * len(methods), args.quiet, "real flights") as progress:
            result = evaluate(real_logs, methods, calibration=LEAVE_ONE_OUT, progress=progress)
        table = with_reference_rows(markdown_table(result), methods)
        print(table, end="")
        print(textwrap.fill(REAL_NOTE, width=100))
        pages.append(
            CampaignPage(
                name="real",
                title=f"The {len(real)} real Firefly flights",
                result=result,
                settings={"flights": f"{len(real)} logs in {real_dir}", **settings},
                summary_table=table,
                note=REAL_NOTE + COLUMNS_NOTE,
            )
        )
    else:
        print(
            f"\nNo real Firefly flights in {real_dir}: skipped (set FIREFLY_FLIGHTS_DIR to the folder "
            "holding logcurve_t1.mat … logcurve_t8.mat; see the README)"
        )
    folder = write_campaigns_report(
        pages,
        out,
        title="firefly-vlp demo",
        intro="Every method on the simulated paper campaign"
        + (" and on the real Firefly flights" if real else "")
        + ", scored as the paper scores them.",
        force=args.force,
    )
    print(f"\nwrote the report: {folder / 'index.html'}")
    return 0


FORCE_HELP = (
    "replace an existing output that is not firefly-vlp's own (a file, a folder of yours, a "
    "symbolic link: the link, not its target); an input is never replaced"
)


def cmd_live(args: argparse.Namespace) -> int:
    from firefly_vlp.calibrate import Calibration
    from firefly_vlp.evaluate import LEAVE_ONE_OUT
    from firefly_vlp.io import load_mapping, write_flight
    from firefly_vlp.live import EXTRA_HINT, load_testbed

    try:
        import cflib  # noqa: F401
    except ImportError:
        raise InputError(EXTRA_HINT) from None
    import logging

    from firefly_vlp.live.client import (
        EXIT_NO_LINK,
        EXIT_STATUS,
        LinkError,
        outcome_line,
        recorded_flight,
        run_live,
    )

    localizer = get_localizer(args.method)
    mapping = load_mapping(args.mapping)
    testbed = load_testbed(args.testbed or mapping.testbed)
    calibration = _calibration(args.calibration)
    if calibration == LEAVE_ONE_OUT:
        raise InputError("live takes a calibration file; leave-one-flight-out is an evaluate mode")
    room = calibration.apply(testbed) if isinstance(calibration, Calibration) else testbed
    takeoff = mapping.frame.takeoff_height_m if args.takeoff_height is None else args.takeoff_height
    record = Path(args.record) if args.record else None
    if record is not None and record.exists() and (not record.is_dir() or any(record.iterdir())):
        raise InputError(f"{record}: already exists and is not an empty folder; not overwriting it")
    logging.getLogger("cflib").addHandler(logging.NullHandler())  # cflib's own chatter stays quiet
    logging.getLogger("cflib").propagate = False
    tty = sys.stderr.isatty()

    def status(line: str) -> None:
        sys.stderr.write("\r\033[K" + line)
        sys.stderr.flush()

    try:
        result = run_live(
            args.uri,
            localizer,
            room,
            Path(args.out),
            mapping=mapping,
            takeoff_height_m=takeoff,
            send_extpos=args.send_extpos,
            force=args.force,
            connect_timeout_s=args.connect_timeout,
            link_timeout_s=args.link_timeout,
            idle_stop_s=args.idle_stop,
            duration_s=args.duration,
            keep_received=record is not None,
            status=status if tty else None,
        )
    except LinkError as exc:
        print(f"firefly: error: {exc}", file=sys.stderr)
        return EXIT_NO_LINK
    finally:
        if tty:
            sys.stderr.write("\r\033[K")
    written = [args.out] if result.wrote_estimates else []
    if record is not None:
        try:
            write_flight(
                recorded_flight(
                    result, mapping, testbed, name=record.name, where=args.uri, takeoff_height_m=takeoff
                ),
                record,
            )
            written.append(f"record {record}")
        except InputError as exc:
            written.append(f"no record ({exc})")
    code = EXIT_STATUS[result.reason]
    line = outcome_line(result, args.uri, args.method, written)
    print(line if code == 0 else f"firefly: {line}", file=sys.stdout if code == 0 else sys.stderr)
    return code


def cmd_emulate(args: argparse.Namespace) -> int:
    import signal
    import threading

    from firefly_vlp.io import load_mapping
    from firefly_vlp.io.outputs import write_file
    from firefly_vlp.live.emulator import Emulator, logged_flight
    from firefly_vlp.scenario import load_scenario

    if bool(args.flight) == bool(args.scenario):
        raise InputError("emulate takes a FLIGHT, or --scenario to simulate one, not both or neither")
    if args.scenario:
        log = load_scenario(args.scenario).simulate(flights=1, seed=args.seed)[0]
    else:
        (log,) = _load_all([args.flight], args)
    extpos_out = Path(args.extpos_out) if args.extpos_out else None
    if extpos_out is not None and extpos_out.exists():
        raise InputError(f"{extpos_out}: already exists; not overwriting it")
    flight = logged_flight(log, load_mapping(args.mapping))
    emulator = Emulator(
        flight,
        host=args.host,
        port=args.port,
        speed=args.speed,
        omit=tuple(args.omit or ()),
        drop_at_s=args.drop_at,
    )
    signal.signal(signal.SIGTERM, signal.default_int_handler)  # stop on SIGTERM as on Ctrl-C
    print(f"emulating {log.name} on {emulator.uri} at {args.speed:g}x real time; Ctrl-C to stop", flush=True)
    try:
        emulator.serve(threading.Event())
    except KeyboardInterrupt:
        pass
    finally:
        emulator.stop()
    played = "the whole flight" if emulator.finished.is_set() else "part of the flight"
    if extpos_out is not None:
        rows = "".join(f"{t:.17g},{x:.9g},{y:.9g},{z:.9g}\n" for t, x, y, z in emulator.extpos)
        write_file(extpos_out, "t_s,x_m,y_m,z_m\n" + rows)
    print(
        f"emulator stopped: served {played} in {emulator.packets_sent} packets, "
        f"received {len(emulator.extpos)} external positions"
        + (f" (wrote {extpos_out})" if extpos_out is not None else ""),
        flush=True,
    )
    return 0


FLIGHT_FORMS = (
    "a Firefly .mat log, a canonical flight folder, a cfclient CSV export (folder of block CSVs) "
    "or a Crazyflie uSD-card log"
)


def _mapping_options(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--mapping",
        metavar="MAP.toml",
        help="for raw Crazyflie logs: which logged variable is which stream (default: the Firefly deck's)",
    )
    p.add_argument(
        "--mocap",
        metavar="FILE",
        help="motion-capture truth (.npy or .csv) for one raw log, aligned to its clock and frame",
    )


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="firefly",
        description="Drone localization with visible light: Firefly, its baselines, and their evaluation.",
        epilog=EXAMPLES,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--version", action="version", version=f"firefly-vlp {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser(
        "convert",
        help="convert a flight between .mat and the canonical folder",
        epilog="example: firefly convert logcurve_t1.mat t1-flight/",
    )
    p.add_argument("input", help=f"a flight: {FLIGHT_FORMS}")
    p.add_argument("output", help="the canonical flight folder to write (new, empty, or our own)")
    p.add_argument("--force", action="store_true", help=FORCE_HELP)
    _mapping_options(p)
    p.set_defaults(func=cmd_convert)

    p = sub.add_parser(
        "locate",
        help="localize one flight and write the estimates CSV",
        epilog="example: firefly locate logcurve_t1.mat --method firefly --out t1.csv",
    )
    p.add_argument("flight", help=f"a flight: {FLIGHT_FORMS}")
    p.add_argument("--method", required=True, help=f"one of: {', '.join(METHODS)} {NON_CAUSAL_NOTE}")
    _mapping_options(p)
    p.add_argument("--out", required=True, help="estimates CSV to write (t_s,x_m,y_m,z_m,...)")
    p.add_argument("--calibration", help="a CAL.toml from `firefly calibrate`")
    p.add_argument("--force", action="store_true", help=FORCE_HELP)
    p.set_defaults(func=cmd_locate)

    p = sub.add_parser(
        "evaluate",
        help="score methods on flights with ground truth",
        epilog="example: firefly evaluate logcurve_t*.mat --method firefly --method indirect-h",
    )
    p.add_argument("flights", nargs="*", help=f"flights: {FLIGHT_FORMS}")
    _mapping_options(p)
    p.add_argument(
        "--scenario",
        help="instead of flights: simulate a scenario's campaign (paper, "
        "firefly-logs or a .toml) and evaluate on it",
    )
    p.add_argument("--seed", type=int, help="with --scenario: the random seed (default: the scenario's)")
    p.add_argument(
        "--method",
        action="append",
        help="repeatable, or a comma list, or `all`; default firefly and indirect-h; known: "
        f"{', '.join(METHODS)} {NON_CAUSAL_NOTE}",
    )
    p.add_argument("--out", help="folder for table.md, summary.csv and flights.csv")
    p.add_argument(
        "--calibration",
        help="a CAL.toml from `firefly calibrate`, or `loo` for "
        "leave-one-flight-out calibration (each flight calibrated on the others)",
    )
    p.add_argument(
        "--report",
        metavar="DIR",
        help="also write a report folder: a self-contained index.html, figures (PNG, SVG) and tables",
    )
    p.add_argument(
        "--quiet", action="store_true", help="print nothing on success (errors still go to stderr)"
    )
    p.add_argument("--force", action="store_true", help=FORCE_HELP)
    p.set_defaults(func=cmd_evaluate)

    p = sub.add_parser(
        "bounds",
        help="Cramér-Rao bound map and Indirect-H false-height map of a testbed at one height",
        epilog="example: firefly bounds --scenario paper --height 1.3 --out bounds/",
    )
    where = p.add_mutually_exclusive_group()
    where.add_argument(
        "--scenario", help="a preset (paper, firefly-logs) or a scenario .toml: its LEDs and receiver noise"
    )
    where.add_argument(
        "--testbed",
        default="paper",
        help=f"a testbed preset with the default reading noise (default paper): {', '.join(sorted(PRESETS))}",
    )
    p.add_argument("--height", type=float, required=True, help="receiver height in the testbed frame (m)")
    p.add_argument(
        "--out", required=True, help="report folder to write (index.html, crlb.csv, ambiguity.csv)"
    )
    p.add_argument(
        "--grid-step", type=float, default=0.05, help="grid spacing over the floor (m, default 0.05)"
    )
    p.add_argument(
        "--ambient",
        type=float,
        help="ambient irradiance at the photodiode (W/m²; default: the scenario's, or 0 for a preset)",
    )
    p.add_argument("--force", action="store_true", help=FORCE_HELP)
    p.add_argument(
        "--calibration",
        metavar="CAL.toml",
        help="a calibration from `firefly calibrate`: its per-LED residual spread is the model error "
        "of the second bound (default: the testbed's assumed log-power spread)",
    )
    p.set_defaults(func=cmd_bounds)

    p = sub.add_parser(
        "calibrate",
        help="fit per-LED gain and Lambertian order on flights with truth",
        epilog="example: firefly calibrate logcurve_t1.mat logcurve_t2.mat --out cal.toml",
    )
    p.add_argument("flights", nargs="+", help="flights with ground truth")
    _mapping_options(p)
    p.add_argument("--out", required=True, help="calibration TOML to write")
    p.add_argument("--gain-only", action="store_true", help="fit the gains only, keep the orders")
    p.add_argument("--force", action="store_true", help=FORCE_HELP)
    p.set_defaults(func=cmd_calibrate)

    p = sub.add_parser(
        "simulate",
        help="simulate flights of a scenario into canonical flight folders",
        epilog="example: firefly simulate --scenario paper --flights 8 --seed 1 --out sim/",
    )
    p.add_argument("--scenario", help="a preset (paper, firefly-logs) or a scenario .toml")
    p.add_argument(
        "--onto",
        metavar="FLIGHT",
        help="instead of a scenario: synthesise the received powers onto this real flight's true poses "
        "(it needs a truth; its other streams are kept) and write one canonical flight folder",
    )
    p.add_argument(
        "--testbed",
        help="with --onto: the LEDs and receiver chain, a preset (paper, firefly-logs; default "
        "firefly-logs) or a scenario/testbed .toml",
    )
    _mapping_options(p)
    p.add_argument("--flights", type=int, help="how many flights (default: the scenario's)")
    p.add_argument("--seed", type=int, help="random seed (default: the scenario's)")
    p.add_argument("--out", required=True, help="folder to write one flight folder per flight into")
    p.add_argument("--force", action="store_true", help=FORCE_HELP)
    p.set_defaults(func=cmd_simulate)

    p = sub.add_parser(
        "demo",
        help="simulate the paper campaign, run every method on it (and on the real flights when "
        "found) and write the HTML report",
        epilog="example: firefly demo --out firefly-demo",
    )
    p.add_argument(
        "--out",
        default="firefly-demo",
        help="report folder (default firefly-demo; a previous report there is replaced)",
    )
    p.add_argument("--flights", type=int, default=8, help="simulated flights (default 8)")
    p.add_argument("--seed", type=int, default=2024, help="random seed (default 2024)")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.add_argument("--force", action="store_true", help=FORCE_HELP)
    p.set_defaults(func=cmd_demo)

    p = sub.add_parser(
        "live",
        help="localize a Crazyflie live over cflib (needs the crazyflie extra)",
        epilog="example: firefly live --uri radio://0/80/2M/E7E7E7E7E7 --method fusion --out est.csv\n"
        "exit status: 0 flight over, 2 bad input or a log variable missing, 3 no answer, "
        "4 link lost, 130 Ctrl-C",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument(
        "--uri", required=True, help="cflib URI: radio://0/80/2M/E7E7E7E7E7, udp://127.0.0.1:19850"
    )
    p.add_argument("--method", required=True, help="a streaming method: firefly, indirect-h, pso, fusion")
    p.add_argument("--out", required=True, help="estimates CSV, written row by row as fixes are made")
    p.add_argument(
        "--testbed",
        help="preset, flight folder or TOML with [testbed] (default: the mapping's, firefly-logs)",
    )
    p.add_argument(
        "--mapping",
        metavar="MAP.toml",
        help="which log variable is which stream (default: the Firefly deck's)",
    )
    p.add_argument("--calibration", help="a CAL.toml from `firefly calibrate`")
    p.add_argument(
        "--takeoff-height", type=float, help="photodiode height on the pad, m (default: the mapping's, 0.2)"
    )
    p.add_argument(
        "--send-extpos", action="store_true", help="send each good fix back as an external position"
    )
    p.add_argument("--record", metavar="FOLDER", help="also write everything received as a flight folder")
    p.add_argument("--force", action="store_true", help="replace an existing --out")
    p.add_argument(
        "--connect-timeout", type=float, default=5.0, help="s to wait for the Crazyflie (default 5)"
    )
    p.add_argument(
        "--link-timeout", type=float, default=1.0, help="s without a packet: link lost (default 1)"
    )
    p.add_argument(
        "--idle-stop", type=float, help="end when no log data arrive for this many s (the flight is over)"
    )
    p.add_argument("--duration", type=float, help="end after this many s of log time")
    p.set_defaults(func=cmd_live)

    p = sub.add_parser(
        "emulate",
        help="serve a flight as an emulated Crazyflie over cflib's UDP link",
        epilog="example: firefly emulate logcurve_t1.mat --port 19850 --speed 4",
    )
    p.add_argument("flight", nargs="?", help="a Firefly .mat log or a canonical flight folder")
    p.add_argument("--scenario", help="instead of FLIGHT: simulate one flight of a scenario")
    p.add_argument("--seed", type=int, help="with --scenario: the random seed")
    p.add_argument("--host", default="127.0.0.1", help="address to listen on (default 127.0.0.1)")
    p.add_argument("--port", type=int, default=19850, help="UDP port (default 19850; 0: any free port)")
    p.add_argument("--speed", type=float, default=1.0, help="times real time (default 1)")
    p.add_argument("--omit", action="append", metavar="VAR", help="leave a log variable out of the TOC")
    p.add_argument("--drop-at", type=float, help="flight time (the log's t_s) at which the link falls silent")
    p.add_argument("--extpos-out", help="CSV to write the external positions received into, on exit")
    _mapping_options(p)
    p.set_defaults(func=cmd_emulate)

    p = sub.add_parser(
        "sweep",
        help="a design study: simulate and evaluate a scenario over a grid or sample of its parameters",
        epilog="example: firefly sweep spacing.toml --out spacing/ --workers 2 (file format: "
        "firefly_vlp.sweep.spec)",
    )
    p.add_argument("file", help="the sweep file (TOML)")
    p.add_argument(
        "--out", required=True, help="the sweep's folder: created, or resumed if it is a sweep's"
    )
    p.add_argument(
        "--scheduler", help="tcp://HOST:PORT of a running Dask scheduler (default: a LocalCluster)"
    )
    p.add_argument(
        "--workers",
        type=int,
        help="workers of the local cluster (default: this machine's cores; 0: in this process)",
    )
    p.add_argument("--force", action="store_true", help=FORCE_HELP + " (a sweep's own folder is resumed)")
    p.add_argument(
        "--quiet", action="store_true", help="print nothing on success (errors still go to stderr)"
    )
    p.set_defaults(func=cmd_sweep)
    return parser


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


def cmd_sweep(args: argparse.Namespace) -> int:
    from firefly_vlp import sweep

    say = _silent if args.quiet else print
    spec = sweep.load_sweep(args.file)  # every field and value checked before any work
    sweep.require_sweep_extra()
    inputs = [args.file, *sweep.input_files(spec)]
    out = sweep.open_sweep_folder(args.out, spec, force=args.force, inputs=inputs)  # or resumed
    pending = len(sweep.pending_points(spec, out))
    with (
        sweep.open_executor(
            args.scheduler, args.workers, lambda text: say(text, file=sys.stderr)
        ) as executor,
        _sweep_progress(pending, args.quiet) as progress,
    ):
        run = sweep.run_sweep(spec, out, executor=executor, progress=progress)
    written = sweep.write_results(spec, out)
    say(
        f"sweep {spec.name}: {run.total} point(s), {run.skipped} already stored, {run.run} run "
        f"({run.failed} failed) in {run.wall_s:.1f} s"
    )
    say(f"wrote {', '.join(str(p) for p in written[:3])} and the figures")
    return 0


@contextlib.contextmanager
def _sweep_progress(total: int, quiet: bool) -> Iterator[Callable[[int, int], None] | None]:
    """A progress bar of a sweep's points (done, failed, time left), or None when quiet or not
    on a terminal."""
    if quiet or not sys.stderr.isatty():
        yield None
        return
    from tqdm import tqdm

    with tqdm(total=total, desc="sweep", unit="point", file=sys.stderr) as bar:

        def step(done: int, failed: int) -> None:
            bar.set_postfix_str(f"failed {failed}", refresh=False)
            bar.update(done - bar.n)

        yield step


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
        with _signals_raise(), warnings.catch_warnings(record=True) as caught:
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


if __name__ == "__main__":
    sys.exit(main())
