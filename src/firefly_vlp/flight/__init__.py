"""The flight side of the simulator: trajectories, quadrotor attitude, IMU and barometer.

The chain, one file each::

    trajectory.py   Kinematics, the Trajectory protocol, HermiteTrajectory (C² knot paths),
                    check_inside_room
    routes.py       PaperRoute (the paper's loop), campaign_flights (eight test flights)
    waypoints.py    WaypointTrajectory, read_waypoints (CSV t_s,x_m,y_m,z_m)
    crazyflie.py    CrazyflieTrajectory, read_crazyflie_csv (uav_trajectories' polynomial CSV)
    quadrotor.py    attitude from acceleration (exact tilt), gusts, oscillation, motors: fly()
    sensors.py      accelerometer, attitude estimate, barometer, millisecond clocks
    streams.py      simulate_sensors(): the four log streams and the true pose at any time
    kernels.py      the compiled arithmetic of the above at many times (numba; the same bits)

Quick start::

    import numpy as np
    from firefly_vlp.flight import PaperRoute, Quadrotor, SensorSuite, simulate_sensors

    sim = simulate_sensors(PaperRoute(), Quadrotor(), SensorSuite(), rng=np.random.default_rng(1))
    sim.acceleration, sim.attitude, sim.barometer, sim.truth      # firefly_vlp.log.Stream
    position_m, attitude_rad = sim.pose(np.arange(0.0, 24.9, 1e-3))  # for the receiver at 1 kHz

Every trajectory gives position, velocity, acceleration (n, 3) and yaw (n,) at any times, in the
testbed frame, and rests at its end points outside its span.  ``Quadrotor.ideal()`` and
``SensorSuite.noiseless()`` switch every disturbance and noise off (then the streams are the
truth exactly); every single source is a parameter that is off at zero.  Randomness comes only
from the Generator passed in: same seed, same bytes.

Lift-off and touchdown (motors, propwash, when disturbances act) are found from where the
trajectory rests at its ends.  A trajectory that starts at rest in the air (a Crazyflie figure
eight, say) looks like one sitting on a pad: pass ``ground=GroundContact.airborne()``.

Defaults, from the eight real Firefly logs (``logcurve_t1..t8``, measured by us):

* tilt while higher than 0.7 m (testbed frame): maximum 5.6-7.0° (median 6.5°), 95th
  percentile 2.9-3.5°, median 1.1°.  With the default gusts (0.15 m/s² per axis, 0.2-1.2 Hz)
  and oscillation (0.2° at 5 Hz; the logs show a small 5 Hz bump worth 0.1-0.15°) the paper
  route reaches 4.6-6.8° (median 5.8°) over 30 seeds, 4.6° of it without disturbances; its bulk
  tilts more (median 2°, 95th percentile 4.3°) because its loop takes 7.2 s where the real drone
  took about 13 s.
* accelerometer: 0.011-0.016 m/s² per axis on the pad with motors off (noise density 0.0018
  m/s²/√Hz at 50 Hz), 0.11-0.27 m/s² above 1 Hz in flight (vibration 0.15, 0.15, 0.22 m/s²).
* barometer: white 0.036-0.060 m on the pad, a wander of about 0.08 m over 1-2 s in flight, and a
  dip of 0.9-2.6 m (median 2 m) when the motors spin up, gone once the drone is a few cm up.
* clocks: acceleration 50 Hz, attitude / truth / barometer 20 Hz, stamps on a ms clock with
  about 2 ms jitter and 5-10 % lost samples (``SensorSuite.firefly_logs()``; exact by default).
"""

from __future__ import annotations

from firefly_vlp.flight.crazyflie import CRAZYFLIE_COLUMNS, CrazyflieTrajectory, read_crazyflie_csv
from firefly_vlp.flight.quadrotor import (
    GRAVITY_MPS2,
    Disturbances,
    FlightMotion,
    GroundContact,
    Quadrotor,
    attitude_for_acceleration,
    attitude_for_thrust,
    draw_disturbances,
    fly,
    ground_contact,
)
from firefly_vlp.flight.routes import PaperRoute, campaign_flights
from firefly_vlp.flight.sensors import (
    Accelerometer,
    AttitudeSensor,
    Barometer,
    SensorSuite,
    StreamClock,
    gauss_markov,
    measure_acceleration,
    measure_attitude,
    measure_barometer,
    random_walk,
    sample_times,
)
from firefly_vlp.flight.streams import SensorStreams, sense, simulate_sensors
from firefly_vlp.flight.trajectory import (
    HermiteTrajectory,
    Kinematics,
    Trajectory,
    check_inside_room,
    smoothstep,
)
from firefly_vlp.flight.waypoints import WAYPOINT_COLUMNS, WaypointTrajectory, read_waypoints

__all__ = [
    "CRAZYFLIE_COLUMNS",
    "GRAVITY_MPS2",
    "WAYPOINT_COLUMNS",
    "Accelerometer",
    "AttitudeSensor",
    "Barometer",
    "CrazyflieTrajectory",
    "Disturbances",
    "FlightMotion",
    "GroundContact",
    "HermiteTrajectory",
    "Kinematics",
    "PaperRoute",
    "Quadrotor",
    "SensorStreams",
    "SensorSuite",
    "StreamClock",
    "Trajectory",
    "WaypointTrajectory",
    "attitude_for_acceleration",
    "attitude_for_thrust",
    "campaign_flights",
    "check_inside_room",
    "draw_disturbances",
    "fly",
    "gauss_markov",
    "ground_contact",
    "measure_acceleration",
    "measure_attitude",
    "measure_barometer",
    "random_walk",
    "read_crazyflie_csv",
    "read_waypoints",
    "sample_times",
    "sense",
    "simulate_sensors",
    "smoothstep",
]
