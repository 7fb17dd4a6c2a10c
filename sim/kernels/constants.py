"""Earth-Moon CR3BP constants and unit conversions.

Values from the paper's table "Parameters of CR3BP dynamics". Everything inside the
numeric kernels is nondimensional: lengths in LU, times in TU, velocities in LU/TU.
Dimensional quantities carry their unit in their name (``_km``, ``_s``, ``_arcsec``)
and are converted here, once, at the edges.
"""

from __future__ import annotations

import math

MU: float = 0.01215058560962404
"""Earth-Moon mass parameter m_Moon / (m_Earth + m_Moon), nondimensional."""

LU_KM: float = 389703.264829278
"""Canonical length unit (Earth-Moon distance), km."""

TU_S: float = 382981.289129055
"""Canonical time unit (1 / mean motion), s."""

VU_KMS: float = LU_KM / TU_S
"""Canonical velocity unit, km/s."""

SECONDS_PER_DAY: float = 86400.0
DAY_TU: float = SECONDS_PER_DAY / TU_S
"""One day in TU."""

SYNODIC_MONTH_DAYS: float = 29.530589
"""Mean synodic month, days (used for the orbits' synodic resonance)."""

SYNODIC_MONTH_TU: float = SYNODIC_MONTH_DAYS * DAY_TU
"""Mean synodic month in TU (about 6.662 TU)."""

ARCSEC_RAD: float = math.pi / (180.0 * 3600.0)
"""One arcsecond in radians."""

EARTH_RADIUS_KM: float = 6378.1363
MOON_RADIUS_KM: float = 1737.4


def km_to_lu(value_km: float) -> float:
    """Length km -> LU."""
    return value_km / LU_KM


def lu_to_km(value_lu: float) -> float:
    """Length LU -> km."""
    return value_lu * LU_KM


def s_to_tu(value_s: float) -> float:
    """Time s -> TU."""
    return value_s / TU_S


def tu_to_s(value_tu: float) -> float:
    """Time TU -> s."""
    return value_tu * TU_S


def tu_to_days(value_tu: float) -> float:
    """Time TU -> days."""
    return value_tu * TU_S / SECONDS_PER_DAY


def days_to_tu(value_days: float) -> float:
    """Time days -> TU."""
    return value_days * DAY_TU


def mps_to_vu(value_mps: float) -> float:
    """Velocity m/s -> LU/TU."""
    return value_mps / 1000.0 / VU_KMS


def vu_to_mps(value_vu: float) -> float:
    """Velocity LU/TU -> m/s."""
    return value_vu * VU_KMS * 1000.0


def arcsec_to_rad(value_arcsec: float) -> float:
    """Angle arcsec -> rad."""
    return value_arcsec * ARCSEC_RAD
