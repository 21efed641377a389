"""The ground floor: where the drone is and how it gets there.

``flight`` owns the geometry of the exploration disk (grid points, ENU metres, latitude and
longitude), the paper's time model and platform profiles (``flight.timing``), the MAVSDK vehicle
client the daemon flies with (``flight.vehicle``), and the software-in-the-loop vehicle
(``flight.sitl``: JSBSim dynamics, a PX4-like autopilot, a MAVLink endpoint and a sim clock). It
imports nothing from ``perception``, ``policy``, ``hil`` or ``logs``: everything else stands on it.
"""
