"""Simulated sessions for demos and tests.

A walking worker, a markerless camera and a drifting inertial suit (see
:mod:`hdtfusion.app.sim.scenario`).
"""

from .scenario import CAMERA, STATIONS, ScenarioConfig, SimulatedSession, demo_workcell, simulate, workcell_in_camera

__all__ = [
    "CAMERA",
    "STATIONS",
    "ScenarioConfig",
    "SimulatedSession",
    "demo_workcell",
    "simulate",
    "workcell_in_camera",
]
