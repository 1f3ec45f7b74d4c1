"""Unit constants: SI inside, these convert at the edges (tables in degrees, flags, files).

``x_deg * DEG`` is the angle in radians, ``x_rad * DEG_PER_RAD`` the angle in degrees.
"""

import math

DEG = math.pi / 180.0  # one degree in radians [rad/deg]
DEG_PER_RAD = 180.0 / math.pi  # one radian in degrees [deg/rad]
