"""The localizers' compiled kernels (numba, cached on disk): the iterative and swept inner loops,
one module per job beside what it computes:

* :mod:`.model`: the compiler's settings, the channel's equations compiled from
  :mod:`~firefly_vlp.channel`'s own source, the testbed as the kernels take it;
* :mod:`.solve`: Firefly's Levenberg–Marquardt solve and linear start (trilateration, firefly);
* :mod:`.sweep`: Indirect-H's exhaustive and fast height sweeps;
* :mod:`.swarm`: PSO's fitness and swarm;
* :mod:`.screen`: the fix screen (:func:`~firefly_vlp.localize.base.screened_fixes`) and the hold
  of the last fix (:func:`~firefly_vlp.localize.base.screened_estimates`);
* :mod:`.height` (with :mod:`.height_state`, its arrays, and :mod:`.barometer_screen`): Firefly's
  height filter, its event functions and their dispatch (streaming: one call per sample; batch:
  a whole event table).

Each kernel is the one definition of its algorithm; the modules that document the maths call it
on any number of rows (epochs), one row when streaming, so batch and streaming run the same
compiled code.

numba is imported when a localizer first runs, not when the package is imported (start-up); the
compiled code is cached beside these files (``cache=True``), so only the first run on an install
compiles (a few seconds), later runs load it.  numba checks a cached kernel against its own
file only, so :mod:`.cache` hashes the sources of every compiled function together and removes
a cache written from other sources before any kernel loads.
"""
