"""The ``firefly`` command line: every command's arguments and help (:func:`build_parser`)."""

from __future__ import annotations

import argparse

from firefly_vlp import __version__
from firefly_vlp.cli.flights import cmd_bounds, cmd_calibrate, cmd_convert, cmd_evaluate, cmd_locate
from firefly_vlp.cli.live import cmd_emulate, cmd_live
from firefly_vlp.cli.simulate import cmd_demo, cmd_simulate
from firefly_vlp.cli.sweep import cmd_sweep
from firefly_vlp.localize import METHODS, get_localizer, is_causal
from firefly_vlp.testbed import PRESETS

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

FORCE_HELP = (
    "replace an existing output that is not firefly-vlp's own (a file, a folder of yours, a "
    "symbolic link: the link, not its target); an input is never replaced"
)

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
    p.add_argument(
        "--calibration",
        help="a CAL.toml from `firefly calibrate` (the method gets the file's fit of the channel model "
        "it assumes, where the file carries it)",
    )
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
        help="a CAL.toml from `firefly calibrate`, or `loo` for leave-one-flight-out calibration "
        "(each flight calibrated on the others), each method in the channel model its estimator "
        "assumes: firefly, indirect-h, indirect-h-fast and pso the paper's Lambertian (each LED's "
        "gain and order), fusion and fusion-smoother each LED's pattern shoulder and diffuse term "
        "too (in each fold whose training flights they fit 10 %% better than the Lambertian, else "
        "the Lambertian); or every method in one model: `loo-lambertian`, `loo-diffuse` (gains, orders and "
        "diffuse terms, channel eq. 1b), `loo-pattern` (and pattern shoulders, channel "
        "led_pattern), `loo-pattern-diffuse` (both)",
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
        help="fit per-LED gain and Lambertian order on flights with truth, and beside them the pattern "
        "shoulder and diffuse term fusion assumes",
        epilog="example: firefly calibrate logcurve_t1.mat logcurve_t2.mat --out cal.toml",
    )
    p.add_argument("flights", nargs="+", help="flights with ground truth")
    _mapping_options(p)
    p.add_argument("--out", required=True, help="calibration TOML to write")
    p.add_argument(
        "--gain-only", action="store_true", help="fit the gains only, keep the orders and diffuse terms"
    )
    p.add_argument(
        "--diffuse",
        action="store_true",
        help="fit each LED's diffuse term too (channel eq. 1b: the room's reflected light)",
    )
    p.add_argument(
        "--pattern",
        action="store_true",
        help="fit each LED's pattern shoulder too (|cos ψ|^m·exp(a·(1 − |cos ψ|)²), channel led_pattern)",
    )
    p.add_argument(
        "--lambertian-only",
        action="store_true",
        help="one fit for every method: the Lambertian's gains and orders (as --gain-only, --diffuse "
        "and --pattern write one fit: theirs). By default the file carries a second fit, each LED's "
        "gain, order, pattern shoulder and diffuse term, which `--calibration CAL.toml` gives the "
        "methods assuming that model (fusion, fusion-smoother)",
    )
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
    p.add_argument(
        "--calibration",
        help="a CAL.toml from `firefly calibrate` (the method gets the file's fit of the channel model "
        "it assumes, where the file carries it)",
    )
    p.add_argument(
        "--takeoff-height", type=float, help="photodiode height on the pad, m (default: the mapping's, 0.2)"
    )
    p.add_argument(
        "--send-extpos", action="store_true", help="send each good fix back as an external position"
    )
    p.add_argument("--record", metavar="FOLDER", help="also write everything received as a flight folder")
    p.add_argument("--force", action="store_true", help=FORCE_HELP + " (--out and --record)")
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
    p.add_argument("--force", action="store_true", help=FORCE_HELP + " (--extpos-out)")
    _mapping_options(p)
    p.set_defaults(func=cmd_emulate)

    p = sub.add_parser(
        "sweep",
        help="a design study: simulate and evaluate a scenario over a grid or sample of its parameters",
        epilog="example: firefly sweep spacing.toml --out spacing/ --workers 2 (file format: "
        "firefly_vlp.sweep.spec)",
    )
    p.add_argument("file", help="the sweep file (TOML)")
    p.add_argument("--out", required=True, help="the sweep's folder: created, or resumed if it is a sweep's")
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
