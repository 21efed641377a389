"""The software-in-the-loop vehicle: JSBSim's F450 under a PX4-like autopilot speaking MAVLink 2.

No PX4 or ArduPilot build can run here, so the project flies its own SITL vehicle through the same
MAVSDK calls it uses on a real drone. Modules, from the physics up:

* :mod:`~flight.sitl.clock` — the sim clock and its speed factor;
* :mod:`~flight.sitl.dynamics` — JSBSim's F450 (its body-rate FCS), state in local NED;
* :mod:`~flight.sitl.control` — setpoint shaping and the position → velocity → attitude → rate cascade;
* :mod:`~flight.sitl.modes` — PX4-like modes (take-off, hold, goto, return, land, auto-disarm);
* :mod:`~flight.sitl.failsafe` — ground-link loss and geofence, pure logic;
* :mod:`~flight.sitl.params` — MAVLink parameters with PX4's names and encoding;
* :mod:`~flight.sitl.commands` — COMMAND_LONG/COMMAND_INT handling and results;
* :mod:`~flight.sitl.telemetry` — message rates and builders;
* :mod:`~flight.sitl.mavlink_endpoint` — MAVLink 2 over UDP (pymavlink);
* :mod:`~flight.sitl.vehicle_sim` — the loop that ties them (``SitlVehicle``, ``SitlConfig``);
* :mod:`~flight.sitl.bench` — ``curiosity bench sitl``.

The camera half of the SITL lives in ``perception.world``; ``hil`` joins the two.
"""
