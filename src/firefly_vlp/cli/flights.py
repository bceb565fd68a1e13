"""The commands on flight files: ``convert``, ``calibrate``, ``locate``, ``evaluate`` and ``bounds``."""

from __future__ import annotations

import argparse
import math
import sys
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING

from firefly_vlp import __version__
from firefly_vlp.channel_models import channel_model
from firefly_vlp.cli.common import (
    INPUT_SUFFIXES,
    calibration_option,
    check_methods,
    load_flights,
    model_log_std,
    progress_bar,
    scenario_inputs,
    silent,
    write_campaign,
)
from firefly_vlp.errors import InputError
from firefly_vlp.localize import get_localizer, is_causal
from firefly_vlp.localize.base import status_summary
from firefly_vlp.testbed import preset

if TYPE_CHECKING:
    from firefly_vlp.analysis.calibrate import Calibration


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


def cmd_calibrate(args: argparse.Namespace) -> int:
    from firefly_vlp.analysis.calibrate import fit_calibration
    from firefly_vlp.analysis.calibration_file import write_calibration
    from firefly_vlp.analysis.testbeds import MODEL_FITS, MODEL_WORDS
    from firefly_vlp.channel_models import LAMBERTIAN
    from firefly_vlp.io.outputs import check_output
    from firefly_vlp.localize import METHODS

    if args.lambertian_only and (args.gain_only or args.diffuse or args.pattern):
        raise InputError(
            "--lambertian-only is the Lambertian's gains and orders alone: not with --gain-only, "
            "--diffuse or --pattern (each of which writes one fit of its own)"
        )
    out = check_output(args.out, "file", inputs=args.flights, force=args.force)
    logs = load_flights(args.flights, args)
    calibration = fit_calibration(
        logs,
        fit_order=not args.gain_only,
        fit_diffuse=args.diffuse and not args.gain_only,
        fit_pattern=args.pattern and not args.gain_only,
        quality=True,
    )
    # By default, beside the Lambertian: each other model a registered method assumes, for it.
    one = args.gain_only or args.diffuse or args.pattern or args.lambertian_only
    assumed = {m: channel_model(get_localizer(m)) for m in METHODS}
    models = [] if one else sorted(set(assumed.values()) - {LAMBERTIAN})
    others = tuple(fit_calibration(logs, **MODEL_FITS[m], quality=True) for m in models)
    calibration = replace(calibration, others=others)
    write_calibration(calibration, out, force=args.force)
    se_method = calibration.fit[0].se_method if calibration.fit else "none"
    print(
        f"per-LED fit on {len(logs)} flight(s), true height above 0.5 m; ± one standard error "
        f"({se_method}); spread: 1.4826·MAD of log(reading / model)"
    )
    fits = (calibration, *others)
    for fit in fits:
        if others:  # which fit is which method's
            users = ", ".join(m for m, model in assumed.items() if model == fit.model)
            print(f"\n{MODEL_WORDS[fit.model]}, for {users}:")
        _print_fit(fit, args.gain_only)
    for fit in fits:
        which = f"{fit.model} fit: " if others else ""
        for f in fit.fit:
            if f.warning:
                print(f"firefly: warning: {which}{f.warning}", file=sys.stderr)
    held = f"{len(fits)} channel models" if others else "one channel model, for every method"
    print(f"wrote {out} (fitted on {len(logs)} flight(s), {held}; fit quality in its [[fit]] tables)")
    return 0


def _print_fit(calibration: Calibration, gain_only: bool) -> None:
    """One fit's per-LED lines."""
    diffuse_w = calibration.diffuse_w or (math.nan,) * len(calibration.gains)  # NaN: not fitted
    shapes = calibration.pattern_shapes or (math.nan,) * len(calibration.gains)
    orders = calibration.lambertian_orders
    per_led = zip(calibration.gains, orders, diffuse_w, shapes, calibration.fit, strict=True)
    for i, (g, m, d, a, f) in enumerate(per_led):
        order = f"{m:.2f}" if gain_only else f"{m:.2f} ± {f.order_se:.2f}"
        diffuse = "" if math.isnan(d) else f"diffuse {1e6 * d:.3f} ± {1e6 * f.diffuse_se_w:.3f} µW, "
        shoulder = "" if math.isnan(a) else f"pattern shoulder {a:.2f}, "
        print(
            f"LED {i + 1}: gain {g:.3f} ± {g * f.gain_rel_se:.3f}, Lambertian order {order}, "
            f"{diffuse}{shoulder}residual spread {f.residual_log_spread:.3f} (log), {f.readings} readings"
        )


def cmd_locate(args: argparse.Namespace) -> int:
    from firefly_vlp.analysis.evaluate import LEAVE_ONE_OUT_MODES, calibrated_logs
    from firefly_vlp.io import write_estimates
    from firefly_vlp.io.outputs import check_output

    if "," in args.method or args.method == "all":
        raise InputError(f"locate runs one method, got {args.method!r}; evaluate takes several")
    localizer = get_localizer(args.method)
    out = check_output(args.out, "file", inputs=[args.flight, args.calibration], force=args.force)
    calibration = calibration_option(args.calibration)
    if calibration in LEAVE_ONE_OUT_MODES:
        raise InputError("locate takes a calibration file; leave-one-flight-out is an evaluate mode")
    # A file with several channel models' fits: the one this method's estimator assumes.
    log = calibrated_logs(load_flights([args.flight], args), calibration, channel_model(localizer))[0]
    estimates = localizer.locate(log)
    write_estimates(estimates, out, force=args.force)
    # The statuses apart (localize.base): ok, degraded (a fix under a suspected fault), held, none.
    print(f"wrote {out}: {len(estimates)} estimates by {args.method} ({status_summary(estimates.status)})")
    if not is_causal(localizer):
        print(f"note: {args.method} is not causal: each estimate uses the whole flight (offline only)")
    return 0


def cmd_evaluate(args: argparse.Namespace) -> int:
    from firefly_vlp.cli.warmup import warming

    methods = check_methods(args.method or ["firefly", "indirect-h"])
    with warming(methods, calibrated=args.calibration is not None, simulates=args.scenario is not None):
        return _evaluate(args, methods)


def _evaluate(args: argparse.Namespace, methods: list[str]) -> int:
    from firefly_vlp.analysis.evaluate import (
        LEAVE_ONE_OUT_MODES,
        LEAVE_ONE_OUT_NAMES,
        MIN_TRUE_HEIGHT_M,
        calibration_mode,
        evaluate,
        markdown_table,
    )
    from firefly_vlp.io.outputs import check_distinct_outputs, check_output
    from firefly_vlp.limits import check_seed
    from firefly_vlp.simulate.scenario import load_scenario

    say = silent if args.quiet else print
    if bool(args.flights) == bool(args.scenario):
        raise InputError("evaluate takes flights, or --scenario to simulate them, not both or neither")
    if args.seed is not None:
        check_seed("--seed", args.seed)
    scenario = load_scenario(args.scenario) if args.scenario else None
    modes = (None, *LEAVE_ONE_OUT_NAMES, *LEAVE_ONE_OUT_MODES)
    calibration_file = None if args.calibration in modes else args.calibration
    inputs = [*args.flights, calibration_file, *scenario_inputs(args.scenario, scenario)]
    # Every output refused now, not after the evaluation.
    check_distinct_outputs({"--out": args.out, "--report": args.report})
    for folder in (args.out, args.report):
        if folder:
            check_output(folder, "folder", inputs=inputs, force=args.force)
    if args.report:
        from firefly_vlp.report.write import check_report_folder

        check_report_folder(args.report, force=args.force)
    calibration = calibration_option(args.calibration)
    if scenario is not None:
        logs = scenario.simulate(seed=args.seed)
        seed = scenario.seed if args.seed is None else args.seed
        source = f"scenario {scenario.name}, {len(logs)} simulated flights, seed {seed}"
    else:
        logs = load_flights(args.flights, args)
        source = ", ".join(args.flights)
    with progress_bar(len(logs) * len(methods), args.quiet, "evaluating") as progress:
        result = evaluate(logs, methods, calibration=calibration, progress=progress)
    mode = calibration_mode(calibration, [get_localizer(m) for m in methods])
    causal = bool(result.summary["causal"].all())
    causality = "causal localizers" if causal else "causal localizers but those marked (non-causal)"
    say(f"{len(logs)} flight(s), {causality}, {mode}\n")
    say(markdown_table(result), end="")
    if args.out:
        written = write_campaign(result, Path(args.out), f"{len(logs)} flights, {mode}", force=args.force)
        say(f"\nwrote {', '.join(str(p) for p in written)}")
    if args.report:
        from firefly_vlp.report.write import write_report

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


def cmd_bounds(args: argparse.Namespace) -> int:
    from firefly_vlp.analysis.ambiguity import height_ambiguity
    from firefly_vlp.analysis.crlb import ReadingNoise, crlb_map
    from firefly_vlp.analysis.floor_grid import clipped_cells
    from firefly_vlp.io.outputs import check_output
    from firefly_vlp.receiver import ChainParams
    from firefly_vlp.report.tables import bounds_summary
    from firefly_vlp.report.write import check_report_folder, write_bounds_report
    from firefly_vlp.simulate.scenario import load_scenario

    check_output(args.out, "folder", inputs=scenario_inputs(args.scenario), force=args.force)
    if args.scenario is not None:
        # The light as it really radiates, and the noise the scenario's receiver chain adds.
        params = load_scenario(args.scenario).params
        if not isinstance(params.receiver, ChainParams):
            raise InputError(
                f"bounds --scenario {args.scenario}: its receiver reads the channel directly, with no "
                "receiver noise to bound a fix by; give a scenario with a receiver chain"
            )
        testbed = params.true_testbed or params.testbed
        noise = ReadingNoise.from_chain(params.receiver, testbed)
        source = f"scenario {args.scenario}"
    else:
        testbed = preset(args.testbed)
        noise = ReadingNoise()
        source = f"testbed preset {args.testbed}"
    if args.ambient is not None:
        noise = replace(noise, ambient_irradiance_w_per_m2=args.ambient)
    spreads, spread_source = model_log_std(args.calibration, testbed.noise.log_std)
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
