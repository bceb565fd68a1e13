"""The commands that simulate: ``simulate`` (a scenario's flights, or light onto a real flight with
``--onto``) and ``demo`` (simulated and real campaigns in one report).
"""

from __future__ import annotations

import argparse
import textwrap
import warnings

import numpy as np

from firefly_vlp import __version__
from firefly_vlp.cli.common import default_flights_dir, load_flights, progress_bar, scenario_inputs
from firefly_vlp.errors import InputError
from firefly_vlp.localize import METHODS, get_localizer, is_causal
from firefly_vlp.log import DataWarning


def cmd_simulate_onto(args: argparse.Namespace) -> int:
    """``simulate --onto FLIGHT``: light synthesised onto a real flight (firefly_vlp.simulate.onto)."""
    from firefly_vlp.io import write_flight
    from firefly_vlp.io.outputs import check_output
    from firefly_vlp.limits import check_seed
    from firefly_vlp.simulate.onto import placement_shift_m, simulate_onto
    from firefly_vlp.simulate.scenario import load_scenario

    if args.scenario is not None or args.flights is not None:
        raise InputError("simulate --onto takes --testbed, not --scenario or --flights")
    scenario = load_scenario(args.testbed or "firefly-logs")
    inputs = [args.onto, getattr(args, "mapping", None), getattr(args, "mocap", None)]
    inputs += scenario_inputs(args.testbed)
    out = check_output(args.out, "folder", inputs=inputs, force=args.force)
    seed = scenario.seed if args.seed is None else check_seed("--seed", args.seed)
    (log,) = load_flights([args.onto], args)
    shift = placement_shift_m(log, scenario.params)
    onto = simulate_onto(log, scenario.params, np.random.default_rng(seed))
    write_flight(onto, out, force=args.force)
    assert onto.power is not None
    print(
        f"placed {log.name} over testbed {scenario.params.testbed.name} (moved by x {shift[0]:+.3f} m, "
        f"y {shift[1]:+.3f} m: its track's centre over the LEDs' centre, heights kept); synthesised "
        f"{len(onto.power)} power readings through scenario {scenario.name!r}'s receiver "
        f"({type(scenario.params.receiver).__name__}), seed {seed}; "
        f"kept {', '.join(n for n in onto.streams if n not in ('power', 'truth'))}; wrote {out}"
    )
    return 0


def cmd_simulate(args: argparse.Namespace) -> int:
    from firefly_vlp.io import write_flight
    from firefly_vlp.io.outputs import check_output, safe_name, staged_folder
    from firefly_vlp.limits import MAX_FLIGHTS, check_count, check_seed
    from firefly_vlp.simulate.scenario import load_scenario

    if args.onto is not None:
        return cmd_simulate_onto(args)
    if args.testbed is not None or args.scenario is None:
        raise InputError("simulate takes --scenario (or --onto FLIGHT with --testbed)")
    scenario = load_scenario(args.scenario)
    out = check_output(args.out, "folder", inputs=scenario_inputs(args.scenario, scenario), force=args.force)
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
    "flights Firefly is far ahead. To simulate the real LEDs: firefly evaluate --scenario firefly-logs. "
    "Fusion is calibrated in its own channel model, each LED's pattern shoulder and diffuse term, as "
    "on the real flights: through this receiver chain the other LEDs' leakage reads as a diffuse term "
    "that a constant cannot follow, which costs fusion here (every method Lambertian: --calibration "
    "loo-lambertian)."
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
    " evals/fix: forward-model evaluations per fix; µs/fix: wall time per fix on this machine (the "
    "median over flights); "
    "improvement: (B − A) / B of the mean error, B the baseline's."
)


def cmd_demo(args: argparse.Namespace) -> int:
    from firefly_vlp.cli.warmup import warming

    methods = [m for m in METHODS if is_causal(get_localizer(m))]  # the real-time methods
    with warming(methods, calibrated=True, simulates=True):  # a first run's kernels on the other cores
        return _demo(args, methods)


def _demo(args: argparse.Namespace, methods: list[str]) -> int:
    from firefly_vlp.analysis.evaluate import (
        LEAVE_ONE_OUT,
        MIN_TRUE_HEIGHT_M,
        calibration_mode,
        evaluate,
        markdown_table,
    )
    from firefly_vlp.io.outputs import check_output
    from firefly_vlp.limits import MAX_FLIGHTS, check_count, check_seed

    real_dir = default_flights_dir()
    real = sorted(real_dir.glob("logcurve_t*.mat")) if real_dir.is_dir() else []
    out = check_output(args.out, "folder", inputs=real, force=args.force)
    check_seed("--seed", args.seed)
    check_count("--flights", args.flights, MAX_FLIGHTS)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DataWarning)  # the logs' known trailing rows
        real_logs = load_flights([str(p) for p in real])  # a broken log stops the demo before any work
    from firefly_vlp.analysis.paper import with_reference_rows
    from firefly_vlp.report.write import CampaignPage, check_report_folder, write_campaigns_report
    from firefly_vlp.simulate.scenario import load_scenario

    check_report_folder(out, force=args.force)  # refuse now, not after the evaluation
    scenario = load_scenario("paper")
    logs = scenario.simulate(flights=args.flights, seed=args.seed)
    print(
        f"Simulated the paper's campaign: {len(logs)} flights over the paper's testbed, through the "
        f"firmware-like receiver chain (scenario 'paper', seed {args.seed}), scored with "
        "leave-one-flight-out calibration as the real flights are\n"
    )
    with progress_bar(len(logs) * len(methods), args.quiet, "simulated campaign") as progress:
        result = evaluate(logs, methods, calibration=LEAVE_ONE_OUT, progress=progress)
    print(markdown_table(result), end="")
    print(textwrap.fill(SIMULATED_NOTE, width=100))
    settings = {
        "calibration": calibration_mode(LEAVE_ONE_OUT, [get_localizer(m) for m in methods]),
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
            # Each flight's four figures were 90 % of the demo's drawing time (64 of its 70).
            flight_figures_command=(
                f"firefly simulate --scenario paper --flights {len(logs)} --seed {args.seed} --out sim/ && "
                f"firefly evaluate sim/* --method {','.join(methods)} --calibration loo --report sim-report/"
            ),
        )
    ]
    if real:
        print(
            f"\nReal Firefly flights found in {real_dir}: {len(real)} logs, "
            "leave-one-flight-out calibration; the paper's rows beside ours\n"
        )
        with progress_bar(len(real_logs) * len(methods), args.quiet, "real flights") as progress:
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
                flight_figures_command=(
                    f"firefly evaluate {real_dir}/logcurve_t*.mat --method {','.join(methods)} "
                    "--calibration loo --report real-report/"
                ),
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
