"""International Standard Atmosphere, troposphere and lower stratosphere (0-20 km).

Every function here takes the **geometric** altitude h [m] (height above mean sea level, what
the plant integrates as -z_E and what the tables' ``altitude [m]`` axes mean) and converts it
to the geopotential altitude of the ISA layer formulas, H = R_E h / (R_E + h) with
R_E = 6 356 766 m (ISO 2533); the difference is 5.7 m at 6000 m and 15.7 m at 10 km.
:func:`isa_geopotential` takes H directly.

Valid for floats and CasADi expressions. The tropopause (H = 11 km) is joined by a tanh blend
of the two exact layers over about 50 m, so the density and its derivatives are smooth for the
integrator; the blended values differ from the exact ISA by less than 5e-4 (relative), and by
less than 1e-10 more than 500 m away from the tropopause.
"""

import math

import casadi as ca

from hera_sym.core.smooth import smooth_clip, step

G0 = 9.80665  # standard gravity [m/s^2]
R_AIR = 287.05287  # specific gas constant of air [J/(kg K)]
GAMMA_AIR = 1.4  # ratio of specific heats [-]
T0 = 288.15  # sea-level temperature [K]
P0 = 101325.0  # sea-level pressure [Pa]
A0 = math.sqrt(GAMMA_AIR * R_AIR * T0)  # sea-level speed of sound [m/s]
LAPSE = 0.0065  # tropospheric lapse rate [K/m]
H_TROPOPAUSE = 11000.0  # geopotential [m]
EARTH_RADIUS = 6356766.0  # radius of the geopotential conversion (ISO 2533) [m]
T11 = T0 - LAPSE * H_TROPOPAUSE  # [K]
P11 = P0 * (T11 / T0) ** (G0 / (R_AIR * LAPSE))  # [Pa]
BLEND_WIDTH = 50.0  # [m]
H_MAX = 20000.0  # upper limit of the lower stratosphere: the model's validity, geopotential [m]
# far outside the validity the altitude is smoothly clipped, so the state stays finite (the
# tropospheric formula alone turns NaN above 44 km); the clip is invisible inside it
H_CLIP = (-20000.0, 40000.0)  # geometric [m]
CLIP_WIDTH = 0.1  # [m]


def geopotential_altitude(h):
    """Geopotential altitude H [m] of the geometric altitude h [m]: R_E h / (R_E + h)."""
    return EARTH_RADIUS * h / (EARTH_RADIUS + h)


def isa(h):
    """ISA state at geometric altitude ``h`` [m] (converted to geopotential inside).

    Returns
    -------
    (T [K], p [Pa], rho [kg/m^3], a [m/s])

    Valid from sea level (and below) to ``H_MAX``; far outside, the altitude is smoothly
    clipped into ``H_CLIP`` so that the state stays finite (the clip is exact to rounding
    inside it).
    """
    h = smooth_clip(h, H_CLIP[0], H_CLIP[1], CLIP_WIDTH)
    return isa_geopotential(geopotential_altitude(h))


def isa_geopotential(h):
    """ISA state (T [K], p [Pa], rho [kg/m^3], a [m/s]) at geopotential altitude ``h`` [m]
    (no range clip: the tropospheric formula turns NaN above 44 km)."""
    s = step(h - H_TROPOPAUSE, BLEND_WIDTH)
    t_trop = T0 - LAPSE * h
    p_trop = P0 * (t_trop / T0) ** (G0 / (R_AIR * LAPSE))
    p_strat = P11 * ca.exp(-G0 * (h - H_TROPOPAUSE) / (R_AIR * T11))
    t = (1.0 - s) * t_trop + s * T11
    p = (1.0 - s) * p_trop + s * p_strat
    rho = p / (R_AIR * t)
    a = ca.sqrt(GAMMA_AIR * R_AIR * t)
    return t, p, rho, a


def density(h):
    """ISA density [kg/m^3] at geometric altitude h [m]."""
    return isa(h)[2]


def sound_speed(h):
    """ISA speed of sound [m/s] at geometric altitude h [m]."""
    return isa(h)[3]


def cas_from_tas(v_tas, h):
    """Calibrated airspeed [m/s] from true airspeed [m/s] at geometric altitude h [m] (subsonic,
    compressible: impact pressure from the isentropic relation)."""
    _, p, _, a = isa(h)
    m2 = (v_tas / a) ** 2
    qc = p * ((1.0 + 0.2 * m2) ** 3.5 - 1.0)
    return A0 * ca.sqrt(5.0 * ((qc / P0 + 1.0) ** (2.0 / 7.0) - 1.0))


def tas_from_cas(cas, h):
    """True airspeed [m/s] from calibrated airspeed [m/s] at geometric altitude h [m]
    (subsonic); the inverse of :func:`cas_from_tas`, for floats and CasADi expressions."""
    _, p, _, a = isa(h)
    qc = P0 * ((1.0 + 0.2 * (cas / A0) ** 2) ** 3.5 - 1.0)
    mach = ca.sqrt(5.0 * ((qc / p + 1.0) ** (2.0 / 7.0) - 1.0))
    if isinstance(mach, ca.DM):
        return float(mach * a)
    return mach * a
