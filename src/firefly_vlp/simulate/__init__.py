"""Simulated flights, from a trajectory to a :class:`~firefly_vlp.log.FlightLog` like the real ones.

=================== ============================================================================
module              simulates
=================== ============================================================================
``simulator``       ``simulate_flight``: flight -> channel -> the receiver ``SimulationParams``
                    names, chosen by its type (``ChainParams`` or ``DirectReadings``)
``full_chain``      the ``ChainParams`` receiver: square waves, photodiode, ADC, FFT
``direct_readings`` the ``DirectReadings`` receiver: the channel at the true pose times a
                    log-normal error (no chain: what exact-recovery tests need)
``compiled``        the channel at every ADC sample, through its compiled twin
``onto``            light onto a real flight's true poses (a log without a photodiode)
``scenario``        named presets and TOML scenario files: testbed, receiver, route, noise
``faults``          sensor faults injected into a flight, and an estimator's recovery from them
=================== ============================================================================

The flight itself (trajectories, quadrotor, IMU, barometer) is :mod:`firefly_vlp.flight`; the
receiver chain is :mod:`firefly_vlp.receiver`.
"""
