"""The twin in its workcell: zones, visits, intrusions, and ergonomics and stress per zone.

The twin in its workcell: which zone the operator is in, visits, intrusions into robot and
restricted zones, and ergonomics and stress per zone (see docs/workcell.md).

Joint angles do not change under a rigid transform, so posture scores come from the inertial suit
whether or not it was aligned. Where the operator is does depend on the alignment: the suit alone
drifts by metres over an hour and the camera alone loses the person. The functions here take the
fused (aligned) skeleton in the workcell's frame.

Examples
--------
>>> from hdtfusion.workcell import Workcell
>>> cell = Workcell.from_yaml('''
... workcell:
...   frame: camera
...   up: [0, -1, 0]
...   zones:
...     - {name: station 1, kind: station, polygon: [[-0.6, -0.5], [0.6, -0.5], [0.6, 0.8], [-0.6, 0.8]]}
... ''')
>>> cell.zones[0].name, cell.zones[0].area_m2
('station 1', 1.56)
"""

from .indicators import ZONE_COLUMNS, PostureSeries, per_zone
from .occupancy import ZONE_NONE, ZONE_UNKNOWN, Intrusion, Occupancy, Visit, occupancy
from .tracker import TrackerState, ZoneTracker
from .zones import (
    ZONE_KINDS,
    Workcell,
    Zone,
    floor_basis,
    in_polygon,
    polygon_distance,
    prism_distance,
    unit_up,
)

__all__ = [
    "ZONE_COLUMNS",
    "ZONE_KINDS",
    "ZONE_NONE",
    "ZONE_UNKNOWN",
    "Intrusion",
    "Occupancy",
    "PostureSeries",
    "TrackerState",
    "Visit",
    "Workcell",
    "Zone",
    "ZoneTracker",
    "floor_basis",
    "in_polygon",
    "occupancy",
    "per_zone",
    "polygon_distance",
    "prism_distance",
    "unit_up",
]
