"""Simulated flights, from a trajectory to a :class:`~firefly_vlp.log.FlightLog` like the real ones.

=================== ============================================================================
module              simulates
=================== ============================================================================
``full_chain``      flight -> channel -> the receiver chain (square waves, photodiode, ADC, FFT)
``direct_readings`` flight -> channel readings at the true pose times a log-normal error (no
                    receiver chain: what exact-recovery tests need)
``onto``            light onto a real flight's true poses (a log without a photodiode)
``scenario``        named presets and TOML scenario files: testbed, receiver, route, noise
``faults``          sensor faults injected into a flight, and an estimator's recovery from them
=================== ============================================================================

The flight itself (trajectories, quadrotor, IMU, barometer) is :mod:`firefly_vlp.flight`; the
receiver chain is :mod:`firefly_vlp.receiver`.
"""
