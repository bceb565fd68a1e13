"""Issue 14's figures in one run: every method's fixes/s beside its arithmetic, start-up, the demo,
the LOFO evaluation, the simulator's speed and memory.

Run (one core, as the issue's figures are)::

    taskset -c 0 python benchmarks/bench_speed.py [--skip demo,lofo,...] [--sim-memory-s 3600]

Sections (``--skip`` takes their names):

* ``localize``: per registered method, fixes/s in batch (the flights joined end to end into one
  log, one ``locate``) and streaming (every sample pushed, :func:`locate_per_epoch`), both in
  CPU time (``time.process_time``, best of a few: the machine is shared), beside the arithmetic
  estimate of one fix (flops, from the model evaluations it reports and the flops one
  evaluation takes per LED, :data:`FLOPS_PER_EVALUATION_PER_LED`) and the ratio of the measured
  time to that arithmetic at 1 Gflop/s (a conservative scalar rate for one core);
* ``startup``: ``firefly --version`` and ``import firefly_vlp.cli`` in fresh processes (CPU time
  of the child, best of 5, and wall);
* ``demo``: ``firefly demo`` in a fresh process (CPU and wall; on an empty compiled-kernel cache,
  then a warm one), and its parts measured in this process: the simulated campaign, and each
  method's LOFO evaluation on it and on the real flights (so fusion's share is visible);
* ``lofo``: ``firefly evaluate`` of the 8 real flights with the 5 causal methods and
  ``--calibration loo`` in a fresh process (CPU and wall: the issue's row), then the same
  leave-one-flight-out ``evaluate`` in this process (5 methods, and all 6);
* ``jit``: the first run's compile, per module (``firefly demo`` on a fresh copy of the package:
  :mod:`_compile_times`), then every method on one synthetic flight in a fresh process, on an
  empty compiled-kernel cache (what the first run after an install pays: numba compiles) and on
  the warm one;
* ``simulator``: flight-seconds simulated per CPU-second with 4 LEDs (the paper's scenario), the
  receiver-noise set-up of a scenario (4 and 16 LEDs), and the peak memory of one
  ``--sim-memory-s`` flight with 16 LEDs (a fresh process; its peak RSS less the same process's
  RSS before simulating).
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import resource
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

#: Flops of one model evaluation per LED, by method, counted from the kernels:
#: firefly: the channel and its gradient (geometry 17, eq. 1 with a power 25, eq. 2 15, the
#: weighted residual and its two derivatives 8) ~ 65, the Indirect-H candidate heights it counts
#: as evaluations too, at the sweep's ~16; we take 65 for all (an overestimate of the arithmetic,
#: so the ratio is a lower bound on the overhead).  indirect-h: a candidate height, eq. 3 scaled,
#: eq. 5 applied, eq. 6's residual ~ 16.  pso: eq. 1 (geometry 17, the power 25, the rest 8) and
#: eq. 7's residual ~ 50.  fusion: per LED per evaluation, the tilt-aware model and gradient, ~ 65
#: (its own Firefly 2D fixes, where it needs them, count their evaluations too), plus its EKF
#: algebra, which the evaluations do not count: :func:`fusion_algebra_flops`.
FLOPS_PER_EVALUATION_PER_LED = {
    "firefly": 65,
    "indirect-h": 16,
    "indirect-h-fast": 16,
    "pso": 50,
    "fusion": 65,
    "fusion-smoother": 65,
}
#: Fusion's EKF algebra, counted from its kernels (9 states: fusion/models.DIM): a prediction
#: at every sample (F·x 162, F·P over F's ~12 non-zeros ~ 216, (F·P)·Fᵀ 1458, Q ~ 40: ~ 1870);
#: a scalar update (barometer, a bound: P·hᵀ, the gain, the covariance's rank-one update and
#: its symmetrisation: ~ 490); per IEKF iteration with k LEDs kept, H·P·Hᵀ, the k × k solve
#: and the gain (~ 2·9·9·k + 2·9·k² + k³ + 2·9·9·k: ~ 1650 for k = 4, ~ 412 per LED).  (Until
#: session 5 these were counted for 7 states, 1000 / 200 / 325, which the state had outgrown.)
FUSION_PREDICT_FLOPS = 1870
FUSION_SCALAR_UPDATE_FLOPS = 490
FUSION_ITERATION_FLOPS_PER_LED = 412


def fusion_algebra_flops(log, evals_per_fix: float) -> float:
    """Fusion's EKF algebra per fix (flops) on ``log``: a prediction per sample of any stream,
    a scalar update per barometer sample, and the IEKF's algebra per evaluation (an upper
    bound: its own 2D fixes count as evaluations too)."""
    samples = sum(len(s) for s in (log.acceleration, log.attitude, log.barometer, log.power))
    epochs = len(log.power)
    n_leds = log.testbed.n_leds
    return (
        samples / epochs * FUSION_PREDICT_FLOPS
        + len(log.barometer) / epochs * FUSION_SCALAR_UPDATE_FLOPS
        + evals_per_fix * n_leds * FUSION_ITERATION_FLOPS_PER_LED
    )


def smoother_backward_flops(d: int, nonzeros_f: int) -> float:
    """The Rauch–Tung–Striebel pass's arithmetic per recorded step (flops, compiled/rts.py), for
    d states (all uncertain: the gain's active set is at most d) and F's non-zeros: F·P_k|k over
    F's non-zeros (2·nnz·d); the gain's solve with d right-hand sides (LU 2/3·d³, substitution
    2·d³); the differences x and P (d + d²); C·Δx (2·d²); C·ΔP·Cᵀ (two products, 4·d³); P_k|k
    added (d² + d) and symmetrised (2·d²).  For d = 9 and F's 12 non-zeros: 5,580."""
    return 2 * nonzeros_f * d + (2 / 3 + 2 + 4) * d**3 + 6 * d**2 + 2 * d


def smoother_backward(log) -> tuple[float, int, int, float]:
    """The smoother's backward pass on ``log``: (its recorded steps per fix, the forward pass's
    samples that update the state (barometer, power, a pad projection), which the pass visits;
    the state's size; F's non-zeros; the pass's own CPU time per fix (s), timed alone on the
    recorded steps: the check of its count), from a forward pass of its own recording filter."""
    from firefly_vlp.localize.smoother import FusionSmoother, _RecordingStream, rts_smooth, step_transitions
    from firefly_vlp.localize.streaming import replay

    smoother = FusionSmoother()
    forward = _RecordingStream(smoother, log.testbed, log.takeoff_height_m)
    replay(log, forward)
    t, x_prior, p_prior, x_post, p_post, resets = (np.array(c) for c in zip(*forward.records, strict=True))
    f = step_transitions(smoother.params, t, x_prior.shape[1])  # as the smoother builds it
    breaks = np.diff(resets, prepend=0) > 0
    seconds = cpu_best_of(3, lambda: rts_smooth(x_prior, p_prior, x_post, p_post, f, breaks))
    nonzeros = int(np.count_nonzero(f[len(f) // 2]))
    return len(t) / len(log.power), x_post.shape[1], nonzeros, seconds / len(log.power)


#: The rate the arithmetic estimate assumes (flop/s).
ARITHMETIC_RATE = 1e9


def cpu_best_of(n: int, run: Callable[[], object]) -> float:
    """The shortest of ``n`` CPU times (s, this process) of ``run()``."""
    best = math.inf
    for _ in range(n):
        start = time.process_time()
        run()
        best = min(best, time.process_time() - start)
    return best


def child_run(cmd: list[str], **kwargs: object) -> tuple[float, float, subprocess.CompletedProcess]:
    """Run ``cmd``; (CPU s of the child, wall s, the completed process)."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    done = subprocess.run(cmd, capture_output=True, text=True, check=False, **kwargs)  # type: ignore[call-overload]
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    if done.returncode:
        raise RuntimeError(f"{cmd} failed: {done.stderr[-2000:]}")
    return cpu, wall, done


def _flights():
    sys.path.insert(0, str(Path(__file__).parent))
    from _timing import real_flights
    from firefly_vlp.flight import PaperRoute
    from firefly_vlp.simulate.direct_readings import DirectReadings
    from firefly_vlp.simulate.simulator import SimulationParams, simulate_flight
    from firefly_vlp.testbed import Testbed

    real = real_flights()
    if real:
        return "real Firefly flights", real
    rng = np.random.default_rng(0)
    params = SimulationParams(testbed=Testbed.paper(), receiver=DirectReadings())
    return "synthetic flights", [simulate_flight(params, PaperRoute(), rng) for _ in range(8)]


def _joined(logs):
    from bench_localize import _joined as join

    return join(logs)


def localize_section() -> None:
    from firefly_vlp.localize import METHODS, get_localizer, is_causal, locate_per_epoch

    label, logs = _flights()
    long_log = _joined(logs)
    n_leds = long_log.testbed.n_leds
    print(f"\n## localize: {label}, joined into one log of {len(long_log.power)} epochs; CPU time")
    print(
        f"{'method':>16} {'batch fix/s':>12} {'stream fix/s':>13} {'evals/fix':>10} {'flop/fix':>10} "
        f"{'arith fix/s':>12} {'batch/arith':>12} {'stream/arith':>13}"
    )
    for name in METHODS:
        localizer = get_localizer(name)
        localizer.locate(logs[0])  # warm-up: imports, compiled kernels' caches
        estimates = localizer.locate(long_log)
        repeats = 3 if name not in ("pso", "fusion", "fusion-smoother") else 1
        batch_s = cpu_best_of(repeats, lambda loc=localizer: loc.locate(long_log))
        batch_rate = len(long_log.power) / batch_s
        stream_rate = math.nan
        if is_causal(localizer):  # a non-causal method has no streaming form
            # Streaming: the slow methods over a part of the flights (the rate is per fix).
            part = logs if name in ("firefly", "indirect-h-fast") else logs[:2]
            stream_s = cpu_best_of(1, lambda loc=localizer, p=part: [locate_per_epoch(loc, lg) for lg in p])
            stream_rate = sum(len(lg.power) for lg in part) / stream_s
        evals = estimates.evals_per_fix
        per_led = FLOPS_PER_EVALUATION_PER_LED.get(name, math.nan)
        flops = evals * n_leds * per_led
        if name.startswith("fusion"):
            flops += fusion_algebra_flops(long_log, evals)
        if name == "fusion-smoother":
            # Its backward pass too (until session 6 the row counted the forward filter alone).
            records, d, nonzeros, pass_s = smoother_backward(long_log)
            backward = records * smoother_backward_flops(d, nonzeros)
            print(
                f"{'':>16} (fusion-smoother: forward {flops:.0f} + backward {backward:.0f} flop/fix: "
                f"{records:.2f} recorded steps per fix x {smoother_backward_flops(d, nonzeros):.0f} "
                f"for {d} states, F's {nonzeros} non-zeros; the forward count alone gives "
                f"{ARITHMETIC_RATE / flops / batch_rate:.1f}x; the backward pass alone "
                f"{pass_s * 1e6:.1f} us/fix = {pass_s * ARITHMETIC_RATE / backward:.1f}x its count)"
            )
            flops += backward
        arith_rate = ARITHMETIC_RATE / flops
        print(
            f"{name:>16} {batch_rate:12.0f} {stream_rate:13.0f} {evals:10.0f} {flops:10.0f} "
            f"{arith_rate:12.0f} {arith_rate / batch_rate:11.1f}x {arith_rate / stream_rate:12.1f}x"
        )
    print("(batch/arith: how many times the arithmetic at 1 Gflop/s one fix costs; issue 14 asks ≤ ~10)")


def startup_section() -> None:
    print("\n## start-up: fresh processes, CPU s of the child (best of 5) and wall s")
    firefly = str(Path(sys.executable).with_name("firefly"))
    for label, cmd in (
        ("firefly --version", [firefly, "--version"]),
        ("import firefly_vlp.cli", [sys.executable, "-c", "import firefly_vlp.cli"]),
        ("import firefly_vlp", [sys.executable, "-c", "import firefly_vlp"]),
    ):
        runs = [child_run(cmd)[:2] for _ in range(5)]
        cpu, wall = min(r[0] for r in runs), min(r[1] for r in runs)
        print(f"{label:>24}: {cpu:.3f} s CPU, {wall:.3f} s wall")


def _numba_cache_env(folder: str) -> dict[str, str]:
    """The environment with numba's on-disk cache in ``folder`` (an empty one: a fresh install)."""
    return {**os.environ, "NUMBA_CACHE_DIR": folder}


def demo_section() -> None:
    from firefly_vlp.analysis.evaluate import LEAVE_ONE_OUT, evaluate
    from firefly_vlp.localize import METHODS
    from firefly_vlp.simulate.scenario import load_scenario

    print("\n## firefly demo: fresh processes (CPU and wall), then its parts in this process (CPU)")
    firefly = str(Path(sys.executable).with_name("firefly"))
    root = Path(__file__).parents[1]
    # Cold: an empty compiled-kernel cache, as on a fresh install (the prebuilt bundle's kernels
    # load, the others compile; with the bundle off, numba compiles all); warm: the same cache
    # again (it loads).  A numba-free build pays neither.
    for bundled in ("", "0"):
        with tempfile.TemporaryDirectory() as cache:
            env = {**_numba_cache_env(cache), "FIREFLY_KERNEL_BUNDLE": bundled}
            for label in ("cold cache", "warm cache"):
                with tempfile.TemporaryDirectory() as out:
                    cpu, wall, _ = child_run([firefly, "demo", "--quiet", "--out", out], cwd=root, env=env)
                print(
                    f"firefly demo --quiet ({label}{', bundle off' if bundled else ''}): "
                    f"{cpu:.2f} s CPU, {wall:.2f} s wall"
                )
    start = time.process_time()
    logs = load_scenario("paper").simulate(flights=8, seed=1)
    print(f"  simulate the paper campaign (8 flights, set-up included): {time.process_time() - start:.2f} s")
    _, real = _flights()
    for label, campaign in (("simulated", logs), ("real", real)):
        for name in METHODS:
            start = time.process_time()
            evaluate(campaign, [name], calibration=LEAVE_ONE_OUT)
            print(f"  {label:>9} LOFO evaluate {name:>16}: {time.process_time() - start:6.2f} s")


def jit_section() -> None:
    print("\n## compiled kernels: first run on an empty cache (compiles) and on a warm one, fresh processes")
    sys.path.insert(0, str(Path(__file__).parent))
    from _compile_times import print_first_run_compile

    print_first_run_compile()
    code = (
        "import numpy as np; from firefly_vlp.localize import METHODS, get_localizer, locate_per_epoch; "
        "from firefly_vlp import DirectReadings, SimulationParams, simulate_flight; "
        "from firefly_vlp.flight import PaperRoute; from firefly_vlp.testbed import Testbed; "
        "params = SimulationParams(testbed=Testbed.paper(), receiver=DirectReadings()); "
        "log = simulate_flight(params, PaperRoute(), np.random.default_rng(0)); "
        "[get_localizer(m).locate(log) for m in METHODS]"
    )
    with tempfile.TemporaryDirectory() as cache:
        for label in ("cold", "warm"):
            cpu, wall, _ = child_run([sys.executable, "-c", code], env=_numba_cache_env(cache))
            print(f"every method on one synthetic flight ({label} cache): {cpu:.2f} s CPU, {wall:.2f} s wall")
    fusion = code.replace("for m in METHODS", "for m in ['fusion']")
    with tempfile.TemporaryDirectory() as cache:
        for label in ("cold", "warm"):
            cpu, wall, _ = child_run([sys.executable, "-c", fusion], env=_numba_cache_env(cache))
            print(f"fusion alone on one synthetic flight ({label} cache): {cpu:.2f} s CPU, {wall:.2f} s wall")


def lofo_section() -> None:
    from firefly_vlp.analysis.evaluate import LEAVE_ONE_OUT, evaluate
    from firefly_vlp.localize import METHODS, get_localizer, is_causal

    sys.path.insert(0, str(Path(__file__).parent))
    from _timing import real_flight_paths

    causal = [m for m in METHODS if is_causal(get_localizer(m))]  # the demo's, and the five
    real = real_flight_paths()
    if real:
        # What a user runs (the row): a fresh process, imports and kernel loading included.
        firefly = str(Path(sys.executable).with_name("firefly"))
        command = [firefly, "evaluate", *map(str, real), "--method", ",".join(causal), "--calibration", "loo"]
        cpu, wall, _ = child_run([*command, "--quiet"])
        print(
            f"\n## firefly evaluate, {len(real)} real flights, {len(causal)} methods, --calibration loo "
            f"(a fresh process): {cpu:.2f} s CPU, {wall:.2f} s wall"
        )
    label, logs = _flights()
    for methods in (causal, list(METHODS)):
        start_cpu, start = time.process_time(), time.perf_counter()
        evaluate(logs, methods, calibration=LEAVE_ONE_OUT)
        cpu, wall = time.process_time() - start_cpu, time.perf_counter() - start
        print(
            f"LOFO evaluate in this process, {len(logs)} {label}, {len(methods)} methods: {cpu:.2f} s CPU, "
            f"{wall:.2f} s wall"
        )


def sixteen_led_testbed():
    """16 LEDs on a 4 × 4 grid on the floor of the paper's room, at distinct frequencies."""
    from firefly_vlp.optics import Led
    from firefly_vlp.testbed import Testbed

    paper = Testbed.paper()
    led = paper.leds[0]
    grid = [(0.25 + 0.5 * i, 0.25 + 0.5 * j, 0.0) for i in range(4) for j in range(4)]
    leds = tuple(
        dataclasses.replace(led, position_m=p, frequency_hz=20.0 + 28.0 * k) for k, p in enumerate(grid)
    )
    assert all(isinstance(x, Led) for x in leds)
    return dataclasses.replace(paper, name="grid16", leds=leds)


def long_trajectory(duration_s: float, seed: int = 0):
    """A ``duration_s`` flight: knots every 5 s at random places 0.6-1.5 m high, rest at each."""
    from firefly_vlp.flight.trajectory import HermiteTrajectory

    rng = np.random.default_rng(seed)
    t = np.arange(0.0, duration_s + 2.5, 5.0)
    pos = np.column_stack(
        [rng.uniform(0.6, 1.4, len(t)), rng.uniform(0.6, 1.4, len(t)), rng.uniform(0.6, 1.5, len(t))]
    )
    zeros = np.zeros_like(pos)
    return HermiteTrajectory(t_s=t, position_m=pos, velocity_mps=zeros, acceleration_mps2=zeros)


def simulator_memory_child(duration_s: float) -> None:
    """(In a fresh process.)  Simulate one ``duration_s`` flight with 16 LEDs; print MB."""
    from firefly_vlp.simulate.scenario import Scenario
    from firefly_vlp.simulate.simulator import simulate_flight

    params = dataclasses.replace(Scenario.paper().params, testbed=sixteen_led_testbed())
    trajectory = long_trajectory(duration_s)
    before = peak_rss_kib()
    start = time.process_time()
    log = simulate_flight(params, trajectory, np.random.default_rng(1))
    cpu = time.process_time() - start
    peak = peak_rss_kib()
    print(f"{peak / 1024:.0f} {(peak - before) / 1024:.0f} {cpu:.2f} {len(log.power)}")


def peak_rss_kib() -> int:
    """This process's peak resident memory (KiB): /proc's VmHWM, which is this program's own.
    (``getrusage``'s ru_maxrss is not: Linux carries it over a fork and exec, so a child started
    by a big parent reports the parent's peak.)"""
    status = Path("/proc/self/status")
    if status.exists():
        for line in status.read_text().splitlines():
            if line.startswith("VmHWM:"):
                return int(line.split()[1])
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss


def simulator_section(memory_s: float) -> None:
    from firefly_vlp.simulate.scenario import Scenario, with_receiver_noise
    from firefly_vlp.simulate.simulator import SimulationParams, simulate_flight

    print("\n## simulator (CPU time)")
    scenario = Scenario.paper()
    trajectories = scenario.trajectories(1)
    simulate_flight(scenario.params, trajectories[0], np.random.default_rng(0))  # warm-up
    flight_s = sum(tr.end_s - tr.start_s for tr in trajectories)
    cpu = cpu_best_of(
        3,
        lambda: [
            simulate_flight(scenario.params, tr, np.random.default_rng(k))
            for k, tr in enumerate(trajectories)
        ],
    )
    print(f"4 LEDs (paper campaign, {flight_s:.0f} flight-s): {flight_s / cpu:.0f} flight-s per CPU-s")
    long = long_trajectory(600.0)
    cpu = cpu_best_of(1, lambda: simulate_flight(scenario.params, long, np.random.default_rng(0)))
    print(f"4 LEDs (one 600 s flight): {600.0 / cpu:.0f} flight-s per CPU-s")
    for testbed in (scenario.params.testbed, sixteen_led_testbed()):
        bare = dataclasses.replace(
            testbed, noise=dataclasses.replace(testbed.noise, crosstalk=(), saturation_w=())
        )
        params = SimulationParams(testbed=bare, receiver=scenario.params.receiver)
        cpu = cpu_best_of(
            1, lambda p=params: with_receiver_noise(p, ("floor_w", "crosstalk", "saturation_w"))
        )
        again = cpu_best_of(
            1, lambda p=params: with_receiver_noise(p, ("floor_w", "crosstalk", "saturation_w"))
        )
        print(f"receiver-noise set-up, {testbed.n_leds} LEDs: {cpu:.2f} s CPU, again {again:.3f} s")
    for seconds in sorted({300.0, memory_s}):
        _, _, done = child_run([sys.executable, __file__, "--sim-memory-child", str(seconds)])
        peak, grew, cpu, epochs = done.stdout.split()
        print(
            f"16 LEDs, one {seconds:.0f} s flight ({epochs} epochs): peak RSS {peak} MB "
            f"(+{grew} MB while simulating), {cpu} s CPU ({seconds / float(cpu):.0f} flight-s per CPU-s)"
        )


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--skip", default="", help="comma-separated sections to skip")
    parser.add_argument("--only", default="", help="comma-separated sections to run")
    parser.add_argument("--sim-memory-s", type=float, default=3600.0)
    parser.add_argument("--sim-memory-child", type=float, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.sim_memory_child:
        simulator_memory_child(args.sim_memory_child)
        return
    sections = {
        "startup": startup_section,
        "localize": localize_section,
        "simulator": lambda: simulator_section(args.sim_memory_s),
        "lofo": lofo_section,
        "demo": demo_section,
        "jit": jit_section,
    }
    only = [s for s in args.only.split(",") if s] or list(sections)
    skip = {s for s in args.skip.split(",") if s}
    affinity = sorted(os.sched_getaffinity(0))
    print(f"bench_speed: CPUs {affinity}, load average {os.getloadavg()[0]:.1f} (a shared machine)")
    for name in only:
        if name not in skip:
            sections[name]()


if __name__ == "__main__":
    main()
