"""The commands that talk to a Crazyflie: ``live`` (locate as the flight goes) and ``emulate`` (an
emulated Crazyflie on loopback, replaying a flight).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from firefly_vlp.channel_models import channel_model
from firefly_vlp.cli.common import calibration_option, load_flights
from firefly_vlp.errors import InputError
from firefly_vlp.localize import get_localizer


def cmd_live(args: argparse.Namespace) -> int:
    from firefly_vlp.analysis.calibrate import Calibration
    from firefly_vlp.analysis.evaluate import LEAVE_ONE_OUT_MODES
    from firefly_vlp.io import load_mapping, write_flight
    from firefly_vlp.live import EXTRA_HINT, load_testbed

    try:
        import cflib  # noqa: F401
    except ImportError:
        raise InputError(EXTRA_HINT) from None
    import logging

    from firefly_vlp.io.outputs import check_distinct_outputs, check_output
    from firefly_vlp.live.client import recorded_flight, run_live
    from firefly_vlp.live.outcome import EXIT_NO_LINK, EXIT_STATUS, LinkError, outcome_line

    # The output policy before any work: neither output an input, nor anything replaced but
    # our own output without --force (the estimates are written row by row, so a crash keeps
    # every row; --force replaces a file or link, never a link's target).
    inputs = [args.testbed, args.mapping, args.calibration]
    check_distinct_outputs({"--out": args.out, "--record": args.record})
    out = check_output(args.out, "file", inputs=inputs, force=args.force)
    if args.record:
        check_output(args.record, "folder", inputs=inputs, force=args.force)
    localizer = get_localizer(args.method)
    mapping = load_mapping(args.mapping)
    testbed = load_testbed(args.testbed or mapping.testbed)
    calibration = calibration_option(args.calibration)
    if calibration in LEAVE_ONE_OUT_MODES:
        raise InputError("live takes a calibration file; leave-one-flight-out is an evaluate mode")
    # A file with several channel models' fits: the one this method's estimator assumes.
    model = channel_model(localizer)
    room = calibration.for_model(model).apply(testbed) if isinstance(calibration, Calibration) else testbed
    takeoff = mapping.frame.takeoff_height_m if args.takeoff_height is None else args.takeoff_height
    record = Path(args.record) if args.record else None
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
            out,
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
                force=args.force,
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
    from firefly_vlp.io.outputs import check_output, write_file
    from firefly_vlp.live.emulator import Emulator, logged_flight
    from firefly_vlp.simulate.scenario import load_scenario

    if bool(args.flight) == bool(args.scenario):
        raise InputError("emulate takes a FLIGHT, or --scenario to simulate one, not both or neither")
    extpos_out = None
    if args.extpos_out:  # checked before any work, written on exit
        inputs = [args.flight, args.scenario, args.mapping]
        extpos_out = check_output(args.extpos_out, "file", inputs=inputs, force=args.force)
    if args.scenario:
        log = load_scenario(args.scenario).simulate(flights=1, seed=args.seed)[0]
    else:
        (log,) = load_flights([args.flight], args)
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
    try:  # Ctrl-C from the moment the line below says it may be pressed
        speed = f"{args.speed:g}x real time"
        print(f"emulating {log.name} on {emulator.uri} at {speed}; Ctrl-C to stop", flush=True)
        emulator.serve(threading.Event())
    except KeyboardInterrupt:
        pass
    finally:
        emulator.stop()
    played = "the whole flight" if emulator.finished.is_set() else "part of the flight"
    if extpos_out is not None:
        rows = "".join(f"{t:.17g},{x:.9g},{y:.9g},{z:.9g}\n" for t, x, y, z in emulator.extpos)
        write_file(extpos_out, "t_s,x_m,y_m,z_m\n" + rows, force=args.force)
    print(
        f"emulator stopped: served {played} in {emulator.packets_sent} packets, "
        f"received {len(emulator.extpos)} external positions"
        + (f" (wrote {extpos_out})" if extpos_out is not None else ""),
        flush=True,
    )
    return 0
