"""The ``sweep`` command: a grid of scenario settings on Dask, resumable."""

from __future__ import annotations

import argparse
import contextlib
import sys
from collections.abc import Callable, Iterator

from firefly_vlp.cli.common import silent


def cmd_sweep(args: argparse.Namespace) -> int:
    from firefly_vlp import sweep

    say = silent if args.quiet else print
    spec = sweep.load_sweep(args.file)  # every field and value checked before any work
    sweep.require_sweep_extra()
    inputs = [args.file, *sweep.input_files(spec)]
    out = sweep.open_sweep_folder(args.out, spec, force=args.force, inputs=inputs)  # or resumed
    pending = len(sweep.pending_points(spec, out))
    with (
        sweep.open_executor(
            args.scheduler, args.workers, lambda text: say(text, file=sys.stderr)
        ) as executor,
        sweep_progress(pending, args.quiet) as progress,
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
def sweep_progress(total: int, quiet: bool) -> Iterator[Callable[[int, int], None] | None]:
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
