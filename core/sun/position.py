"""
Solar position
==============

Where the sun is for an observer at a given place and time, with NREL's Solar
Position Algorithm (SPA, uncertainty +-0.0003 deg for the years -2000..6000),
vectorised over times (and places) with numpy.

- :func:`solar_position`: topocentric zenith, azimuth (from north towards
  east) and elevation, refraction-corrected, plus the intermediate
  astronomical quantities, as a :class:`SolarPosition`.
- :func:`spa_julian`: the same from Julian days (the numeric core).
- :func:`parse_iso_time`: ISO 8601 text with a UTC offset -> aware datetime,
  with an error that says exactly what to type when the offset is missing
  (:func:`core.options.read_iso_time`, stdlib only, re-exported here).
- :func:`julian_day`: aware datetime(s) -> Julian day (UT).
- :func:`delta_t_espenak_meeus`: the default model of Delta T = TT - UT.
- :func:`angular_separation_deg`: great-circle angle between two sky
  directions (e.g. the geo/time sun vs the sun found in the image).

Time scale: ``when`` is taken as UTC (after applying its offset); UT1 - UTC
(< 0.9 s, at most 0.004 deg of hour angle) is ignored. Leap seconds are not
representable in :class:`datetime.datetime`.

References
----------
- Reda, I., Andreas, A. (2004, revised 2008). Solar Position Algorithm for
  Solar Radiation Applications. NREL/TP-560-34302.
- Reda, I., Andreas, A. (2007). Corrigendum to Solar position algorithm for
  solar radiation applications. Solar Energy 81, 838.
- Espenak, F., Meeus, J. (2006). Five Millennium Canon of Solar Eclipses,
  NASA/TP-2006-214141, section 2.6 (polynomial expressions for Delta T).
"""

from __future__ import annotations

import datetime as _dt
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..errors import KasumiInputError
from ..options import TIME_HELP
from ..options import read_iso_time as parse_iso_time
from . import _spa_tables as _tables

__all__ = [
    "ATMOSPHERIC_REFRACTION_AT_SUNRISE_DEG",
    "ELEVATION_RANGE_M",
    "PRESSURE_RANGE_HPA",
    "SUN_RADIUS_DEG",
    "TEMPERATURE_RANGE_C",
    "SolarPosition",
    "angular_separation_deg",
    "delta_t_espenak_meeus",
    "julian_day",
    "parse_iso_time",
    "solar_position",
    "spa_julian",
]

SUN_RADIUS_DEG = 0.26667
"""Apparent angular radius of the solar disc (SPA's constant), degrees."""

ATMOSPHERIC_REFRACTION_AT_SUNRISE_DEG = 0.5667
"""Refraction at the horizon; SPA applies its refraction correction only
while the upper limb is above ``-(SUN_RADIUS_DEG + this)`` degrees."""

PRESSURE_RANGE_HPA = (0.0, 1200.0)
"""Accepted station pressure: 0 (no refraction) up to above any sea-level
record (1084 hPa). Values outside are a unit mistake (Pa, inHg, mmHg)."""

TEMPERATURE_RANGE_C = (-100.0, 70.0)
"""Accepted air temperature, degrees Celsius (outside: a unit mistake, e.g. K)."""

ELEVATION_RANGE_M = (-500.0, 100000.0)
"""Accepted observer elevation above sea level, metres (Dead Sea shore to
balloon altitude; -500 m also catches feet/metre sign mistakes early)."""

_J2000 = 2451545.0
_UNIX_EPOCH_JD = 2440587.5
_EARTH_EQUATORIAL_RADIUS_M = 6378140.0
_EARTH_POLAR_RATIO = 0.99664719
_YEAR_RANGE = (-2000, 6000)


def _terms(table: Iterable[Iterable[tuple[float, float, float]]]) -> list[NDArray[np.float64]]:
    return [np.asarray(t, dtype=np.float64) for t in table]


_L = _terms(_tables.L_TERMS)
_B = _terms(_tables.B_TERMS)
_R = _terms(_tables.R_TERMS)
_NUT_Y = np.asarray(_tables.NUTATION_Y, dtype=np.float64)
_NUT_PE = np.asarray(_tables.NUTATION_PE, dtype=np.float64)


@dataclass(frozen=True)
class SolarPosition:
    """The sun seen by an observer (all angles in degrees).

    Scalars when a single time was given, arrays otherwise.

    Attributes
    ----------
    zenith_deg, azimuth_deg, elevation_deg
        Topocentric, refraction-corrected; azimuth from north towards east in
        [0, 360); ``elevation = 90 - zenith``.
    elevation_uncorrected_deg
        Topocentric elevation without refraction (e0 in the report).
    refraction_deg
        The refraction correction that was added (0 below the horizon).
    declination_deg, right_ascension_deg
        Topocentric declination and right ascension.
    geocentric_declination_deg, geocentric_right_ascension_deg
    hour_angle_deg
        Topocentric local hour angle, in [0, 360).
    equation_of_time_min
        Apparent minus mean solar time, minutes.
    earth_sun_distance_au
        Earth radius vector R.
    julian_day, delta_t_s
        The Julian day (UT) used and Delta T = TT - UT in seconds.
    """

    zenith_deg: float | NDArray[np.float64]
    azimuth_deg: float | NDArray[np.float64]
    elevation_deg: float | NDArray[np.float64]
    elevation_uncorrected_deg: float | NDArray[np.float64]
    refraction_deg: float | NDArray[np.float64]
    declination_deg: float | NDArray[np.float64]
    right_ascension_deg: float | NDArray[np.float64]
    geocentric_declination_deg: float | NDArray[np.float64]
    geocentric_right_ascension_deg: float | NDArray[np.float64]
    hour_angle_deg: float | NDArray[np.float64]
    equation_of_time_min: float | NDArray[np.float64]
    earth_sun_distance_au: float | NDArray[np.float64]
    julian_day: float | NDArray[np.float64]
    delta_t_s: float | NDArray[np.float64]

    @property
    def above_horizon(self) -> bool | NDArray[np.bool_]:
        """True where the centre of the (refracted) disc is above the horizon."""
        return np.asarray(self.elevation_deg) > 0.0 if np.ndim(self.elevation_deg) else bool(self.elevation_deg > 0.0)


# --------------------------------------------------------------------------
# Time handling
# --------------------------------------------------------------------------


def _as_datetimes(when: _dt.datetime | str | Iterable[_dt.datetime | str]) -> tuple[list[_dt.datetime], bool]:
    if isinstance(when, str):
        return [parse_iso_time(when)], True
    if isinstance(when, _dt.datetime):
        return [when], True
    if isinstance(when, _dt.date):
        raise KasumiInputError(f"{when!r} is a date without a time of day; {TIME_HELP}")
    try:
        items = list(when)
    except TypeError:
        raise KasumiInputError(f"expected a datetime with a UTC offset, got {type(when).__name__}") from None
    out: list[_dt.datetime] = []
    for item in items:
        out.extend(_as_datetimes(item)[0])
    return out, False


def julian_day(when: _dt.datetime | str | Iterable[_dt.datetime | str]) -> float | NDArray[np.float64]:
    """Julian day (UT) of aware datetime(s) or ISO 8601 text.

    Raises
    ------
    KasumiInputError
        For naive datetimes (no tzinfo): add a UTC offset.

    Examples
    --------
    >>> import datetime as dt
    >>> tz = dt.timezone(dt.timedelta(hours=-7))
    >>> round(julian_day(dt.datetime(2003, 10, 17, 12, 30, 30, tzinfo=tz)), 6)
    2452930.312847
    """
    times, scalar = _as_datetimes(when)
    secs = np.empty(len(times), dtype=np.float64)
    for i, t in enumerate(times):
        if t.tzinfo is None or t.utcoffset() is None:
            raise KasumiInputError(
                f"datetime {t.isoformat()} is naive (no time zone); give it a UTC offset, e.g. "
                "datetime(..., tzinfo=datetime.timezone.utc) or parse_iso_time('2017-05-20T08:00:00-07:00')"
            )
        # timestamp() is exact to microseconds for aware datetimes, for any year.
        secs[i] = t.timestamp()
    jd = _UNIX_EPOCH_JD + secs / 86400.0
    return float(jd[0]) if scalar else jd


def delta_t_espenak_meeus(year: float | NDArray[np.float64]) -> float | NDArray[np.float64]:
    """Delta T = TT - UT in seconds from the Espenak & Meeus (2006) polynomials.

    Valid -1999..3000 (long-term parabola outside -500..2150). Observed
    values: 63.8 s (2000), 69.4 s (2020); the post-2005 polynomial drifts to
    about +2 s by 2020, which moves the sun by 0.0001 deg: negligible here.

    Parameters
    ----------
    year : float or ndarray
        Decimal year (``y = year + (month - 0.5) / 12`` in the canon).

    Examples
    --------
    >>> round(float(delta_t_espenak_meeus(2000.0)), 2)
    63.86
    """
    y = np.asarray(year, dtype=np.float64)
    dt = np.empty_like(y)

    def seg(lo: float, hi: float) -> NDArray[np.bool_]:
        return (y >= lo) & (y < hi)

    u = (y - 1820.0) / 100.0
    longterm = -20.0 + 32.0 * u * u
    dt[...] = longterm
    m = seg(-500, 500)
    u = y / 100.0
    dt = np.where(m, np.polyval([0.0090316521, 0.022174192, -0.1798452, -5.952053, 33.78311, -1014.41, 10583.6], u), dt)
    m = seg(500, 1600)
    u = (y - 1000.0) / 100.0
    dt = np.where(m, np.polyval([0.0083572073, -0.005050998, -0.8503463, 0.319781, 71.23472, -556.01, 1574.2], u), dt)
    t = y - 1600.0
    dt = np.where(seg(1600, 1700), 120.0 - 0.9808 * t - 0.01532 * t**2 + t**3 / 7129.0, dt)
    t = y - 1700.0
    dt = np.where(seg(1700, 1800), 8.83 + 0.1603 * t - 0.0059285 * t**2 + 0.00013336 * t**3 - t**4 / 1174000.0, dt)
    t = y - 1800.0
    dt = np.where(
        seg(1800, 1860),
        np.polyval(
            [0.000000000875, -0.0000001699, 0.0000121272, -0.00037436, 0.0041116, 0.0068612, -0.332447, 13.72], t
        ),
        dt,
    )
    t = y - 1860.0
    dt = np.where(
        seg(1860, 1900),
        7.62 + 0.5737 * t - 0.251754 * t**2 + 0.01680668 * t**3 - 0.0004473624 * t**4 + t**5 / 233174.0,
        dt,
    )
    t = y - 1900.0
    dt = np.where(seg(1900, 1920), -2.79 + 1.494119 * t - 0.0598939 * t**2 + 0.0061966 * t**3 - 0.000197 * t**4, dt)
    t = y - 1920.0
    dt = np.where(seg(1920, 1941), 21.20 + 0.84493 * t - 0.076100 * t**2 + 0.0020936 * t**3, dt)
    t = y - 1950.0
    dt = np.where(seg(1941, 1961), 29.07 + 0.407 * t - t**2 / 233.0 + t**3 / 2547.0, dt)
    t = y - 1975.0
    dt = np.where(seg(1961, 1986), 45.45 + 1.067 * t - t**2 / 260.0 - t**3 / 718.0, dt)
    t = y - 2000.0
    dt = np.where(
        seg(1986, 2005),
        np.polyval([0.00002373599, 0.000651814, 0.0017275, -0.060374, 0.3345, 63.86], t),
        dt,
    )
    dt = np.where(seg(2005, 2050), 62.92 + 0.32217 * t + 0.005589 * t**2, dt)
    dt = np.where(seg(2050, 2150), longterm - 0.5628 * (2150.0 - y), dt)
    return float(dt) if dt.ndim == 0 else dt


# --------------------------------------------------------------------------
# The algorithm (equation numbers of NREL/TP-560-34302)
# --------------------------------------------------------------------------


def _periodic(series: list[NDArray[np.float64]], jme: NDArray[np.float64]) -> NDArray[np.float64]:
    """Eq. 9-11: sum_i jme^i * sum_k A cos(B + C jme), over all series."""
    total = np.zeros_like(jme)
    for i, t in enumerate(series):
        s = np.sum(t[:, 0] * np.cos(t[:, 1] + t[:, 2] * jme[..., None]), axis=-1)
        total = total + s * jme**i
    return total / 1e8


def _nutation(jce: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Eq. 15-23: nutation in longitude and obliquity, degrees."""
    x = np.stack(
        [
            np.polyval([1.0 / 189474.0, -0.0019142, 445267.11148, 297.85036], jce),
            np.polyval([-1.0 / 300000.0, -0.0001603, 35999.05034, 357.52772], jce),
            np.polyval([1.0 / 56250.0, 0.0086972, 477198.867398, 134.96298], jce),
            np.polyval([1.0 / 327270.0, -0.0036825, 483202.017538, 93.27191], jce),
            np.polyval([1.0 / 450000.0, 0.0020708, -1934.136261, 125.04452], jce),
        ],
        axis=-1,
    )
    arg = np.radians(x @ _NUT_Y.T)  # (..., 63)
    jc = jce[..., None]
    dpsi = np.sum((_NUT_PE[:, 0] + _NUT_PE[:, 1] * jc) * np.sin(arg), axis=-1) / 36e6
    deps = np.sum((_NUT_PE[:, 2] + _NUT_PE[:, 3] * jc) * np.cos(arg), axis=-1) / 36e6
    return dpsi, deps


def _check_site(
    latitude_deg: float | NDArray[np.float64],
    longitude_deg: float | NDArray[np.float64],
    elevation_m: float | NDArray[np.float64],
    pressure_hpa: float | NDArray[np.float64],
    temperature_c: float | NDArray[np.float64],
    delta_t_s: float | NDArray[np.float64] | None,
) -> tuple[
    NDArray[np.float64],
    NDArray[np.float64],
    NDArray[np.float64],
    NDArray[np.float64],
    NDArray[np.float64],
    NDArray[np.float64] | None,
]:
    def finite(name: str, v: float | NDArray[np.float64]) -> NDArray[np.float64]:
        a = np.asarray(v, dtype=np.float64)
        if not np.all(np.isfinite(a)):
            raise KasumiInputError(f"{name} must be a finite number, got {v!r}")
        return a

    lat = finite("latitude", latitude_deg)
    lon = finite("longitude", longitude_deg)
    elev = finite("elevation", elevation_m)
    p = finite("pressure", pressure_hpa)
    temp = finite("temperature", temperature_c)
    if np.any(np.abs(lat) > 90.0):
        raise KasumiInputError(f"latitude {latitude_deg} is outside -90..90 degrees (north positive)")
    if np.any(np.abs(lon) > 180.0):
        raise KasumiInputError(
            f"longitude {longitude_deg} is outside -180..180 degrees (east positive, west negative; "
            "subtract 360 from values above 180)"
        )
    if np.any((elev < ELEVATION_RANGE_M[0]) | (elev > ELEVATION_RANGE_M[1])):
        raise KasumiInputError(
            f"elevation {elevation_m} m is outside {ELEVATION_RANGE_M[0]:g}..{ELEVATION_RANGE_M[1]:g} m"
        )
    if np.any((p < PRESSURE_RANGE_HPA[0]) | (p > PRESSURE_RANGE_HPA[1])):
        raise KasumiInputError(
            f"pressure {pressure_hpa} is outside {PRESSURE_RANGE_HPA[0]:g}..{PRESSURE_RANGE_HPA[1]:g} hPa "
            "(station pressure in hPa = mbar; 1 atm = 1013.25 hPa)"
        )
    if np.any((temp < TEMPERATURE_RANGE_C[0]) | (temp > TEMPERATURE_RANGE_C[1])):
        raise KasumiInputError(
            f"temperature {temperature_c} is outside {TEMPERATURE_RANGE_C[0]:g}..{TEMPERATURE_RANGE_C[1]:g} "
            "degrees Celsius"
        )
    dt = None
    if delta_t_s is not None:
        dt = finite("delta_t", delta_t_s)
        if np.any(np.abs(dt) > 8000.0):
            raise KasumiInputError(f"delta_t {delta_t_s} s is outside -8000..8000 s (TT - UT, about 69 s in 2020)")
    return lat, lon, elev, p, temp, dt


def _wrap360(d: float | NDArray[np.float64]) -> NDArray[np.float64]:
    return np.mod(d, 360.0)


def spa_julian(
    jd: float | NDArray[np.float64],
    latitude_deg: float | NDArray[np.float64],
    longitude_deg: float | NDArray[np.float64],
    elevation_m: float | NDArray[np.float64] = 0.0,
    pressure_hpa: float | NDArray[np.float64] = 1013.25,
    temperature_c: float | NDArray[np.float64] = 12.0,
    delta_t_s: float | NDArray[np.float64] | None = None,
    *,
    details: dict[str, NDArray[np.float64]] | None = None,
) -> SolarPosition:
    """NREL SPA from Julian day(s) (UT); inputs broadcast against each other.

    Parameters
    ----------
    jd : float or ndarray
        Julian day in UT (UTC; UT1 - UTC ignored).
    latitude_deg, longitude_deg : float or ndarray
        Geodetic latitude (north +) and longitude (east +), degrees.
    elevation_m : float or ndarray
        Observer elevation above sea level, metres.
    pressure_hpa, temperature_c : float or ndarray
        Annual-mean or actual station pressure and temperature, used for the
        refraction correction only.
    delta_t_s : float, ndarray or None
        TT - UT in seconds; None uses :func:`delta_t_espenak_meeus`.
    details : dict, optional
        Filled with every intermediate quantity of the report (``L``, ``B``,
        ``R``, ``delta_psi``, ``epsilon``, ``lambda``, ``nu``, ``H``, ``xi``,
        ``e0``, ...), in the report's units, for verification.

    Returns
    -------
    SolarPosition

    Raises
    ------
    KasumiInputError
        For out-of-range inputs or a date outside -2000..6000.

    References
    ----------
    Reda & Andreas (2004, 2008), Sections 3.1-3.15.

    Examples
    --------
    >>> p = spa_julian(2452930.3128472222, 39.742476, -105.1786, 1830.14, 820, 11, 67)
    >>> round(float(p.zenith_deg), 4), round(float(p.azimuth_deg), 4)
    (50.1116, 194.3402)
    """
    jd, lat, lon, elev, p_hpa, temp, dt = _spa_inputs(
        jd, latitude_deg, longitude_deg, elevation_m, pressure_hpa, temperature_c, delta_t_s
    )
    q = _time_scales(jd, dt)  # 3.1
    q.update(_heliocentric(q["jme"]))  # 3.2, 3.3
    q.update(_nutation_obliquity(q["jce"], q["jme"]))  # 3.4, 3.5
    q.update(_geocentric_sun(q))  # 3.6-3.10
    q.update(_topocentric_sun(q, lat, lon, elev))  # 3.11-3.13
    q.update(_refracted_elevation(q, lat, p_hpa, temp))  # 3.14
    q.update(_topocentric_azimuth(q, lat))  # 3.15
    q.update(_equation_of_time(q))  # Appendix A.1
    if details is not None:
        details.update(q)
    return _solar_position(q, dt)


def _spa_inputs(
    jd: float | NDArray[np.float64],
    latitude_deg: float | NDArray[np.float64],
    longitude_deg: float | NDArray[np.float64],
    elevation_m: float | NDArray[np.float64],
    pressure_hpa: float | NDArray[np.float64],
    temperature_c: float | NDArray[np.float64],
    delta_t_s: float | NDArray[np.float64] | None,
) -> tuple[NDArray[np.float64], ...]:
    """Checked, broadcast float64 inputs of :func:`spa_julian` (Delta T from Espenak-Meeus when None)."""
    lat, lon, elev, p_hpa, temp, dt = _check_site(
        latitude_deg, longitude_deg, elevation_m, pressure_hpa, temperature_c, delta_t_s
    )
    jd = np.asarray(jd, dtype=np.float64)
    if not np.all(np.isfinite(jd)):
        raise KasumiInputError("the Julian day must be finite")
    year = 2000.0 + (jd - _J2000) / 365.25
    if np.any((year < _YEAR_RANGE[0]) | (year > _YEAR_RANGE[1])):
        raise KasumiInputError(
            f"the date is outside the SPA's validity range (years {_YEAR_RANGE[0]}..{_YEAR_RANGE[1]})"
        )
    if dt is None:
        dt = np.asarray(delta_t_espenak_meeus(year), dtype=np.float64)
    return tuple(np.broadcast_arrays(jd, lat, lon, elev, p_hpa, temp, dt))


def _time_scales(jd: NDArray[np.float64], dt: NDArray[np.float64]) -> dict[str, NDArray[np.float64]]:
    """3.1: Julian century, ephemeris day/century/millennium."""
    jde = jd + dt / 86400.0
    jce = (jde - _J2000) / 36525.0
    return {"jd": jd, "jc": (jd - _J2000) / 36525.0, "jde": jde, "jce": jce, "jme": jce / 10.0}


def _heliocentric(jme: NDArray[np.float64]) -> dict[str, NDArray[np.float64]]:
    """3.2-3.3: Earth heliocentric longitude, latitude (degrees), radius vector (AU); geocentric theta, beta."""
    L = _wrap360(np.degrees(_periodic(_L, jme)))
    B = np.degrees(_periodic(_B, jme))
    return {"L": L, "B": B, "R": _periodic(_R, jme), "theta": _wrap360(L + 180.0), "beta": -B}


def _nutation_obliquity(jce: NDArray[np.float64], jme: NDArray[np.float64]) -> dict[str, NDArray[np.float64]]:
    """3.4-3.5: nutation in longitude and obliquity, and the true obliquity of the ecliptic (degrees)."""
    dpsi, deps = _nutation(jce)
    eps0 = np.polyval(
        [2.45, 5.79, 27.87, 7.12, -39.05, -249.67, -51.38, 1999.25, -1.55, -4680.93, 84381.448], jme / 10.0
    )
    return {"delta_psi": dpsi, "delta_epsilon": deps, "epsilon0": eps0, "epsilon": eps0 / 3600.0 + deps}


def _geocentric_sun(q: dict[str, NDArray[np.float64]]) -> dict[str, NDArray[np.float64]]:
    """3.6-3.10: aberration, apparent longitude, sidereal time at Greenwich, geocentric RA and declination."""
    dtau = -20.4898 / (3600.0 * q["R"])
    lam = q["theta"] + q["delta_psi"] + dtau
    jd, jc = q["jd"], q["jc"]
    nu0 = _wrap360(280.46061837 + 360.98564736629 * (jd - _J2000) + jc**2 * (0.000387933 - jc / 38710000.0))
    eps_r = np.radians(q["epsilon"])
    lam_r, beta_r = np.radians(lam), np.radians(q["beta"])
    alpha = _wrap360(
        np.degrees(np.arctan2(np.sin(lam_r) * np.cos(eps_r) - np.tan(beta_r) * np.sin(eps_r), np.cos(lam_r)))
    )
    delta = np.degrees(np.arcsin(np.sin(beta_r) * np.cos(eps_r) + np.cos(beta_r) * np.sin(eps_r) * np.sin(lam_r)))
    return {
        "delta_tau": dtau,
        "lambda_": lam,
        "nu0": nu0,
        "nu": nu0 + q["delta_psi"] * np.cos(eps_r),
        "alpha": alpha,
        "delta": delta,
    }


def _topocentric_sun(
    q: dict[str, NDArray[np.float64]], lat: NDArray[np.float64], lon: NDArray[np.float64], elev: NDArray[np.float64]
) -> dict[str, NDArray[np.float64]]:
    """3.11-3.13: local hour angle, parallax, topocentric RA, declination and hour angle (degrees)."""
    H = _wrap360(q["nu"] + lon - q["alpha"])
    xi_r = np.radians(8.794 / (3600.0 * q["R"]))
    lat_r = np.radians(lat)
    uu = np.arctan(_EARTH_POLAR_RATIO * np.tan(lat_r))
    x = np.cos(uu) + elev / _EARTH_EQUATORIAL_RADIUS_M * np.cos(lat_r)
    y = _EARTH_POLAR_RATIO * np.sin(uu) + elev / _EARTH_EQUATORIAL_RADIUS_M * np.sin(lat_r)
    H_r, delta_r = np.radians(H), np.radians(q["delta"])
    denom = np.cos(delta_r) - x * np.sin(xi_r) * np.cos(H_r)
    dalpha = np.degrees(np.arctan2(-x * np.sin(xi_r) * np.sin(H_r), denom))
    delta_p = np.degrees(np.arctan2((np.sin(delta_r) - y * np.sin(xi_r)) * np.cos(np.radians(dalpha)), denom))
    return {
        "H": H,
        "xi": np.degrees(xi_r),
        "delta_alpha": dalpha,
        "alpha_prime": q["alpha"] + dalpha,
        "delta_prime": delta_p,
        "H_prime": H - dalpha,
    }


def _refracted_elevation(
    q: dict[str, NDArray[np.float64]], lat: NDArray[np.float64], p_hpa: NDArray[np.float64], temp: NDArray[np.float64]
) -> dict[str, NDArray[np.float64]]:
    """3.14: topocentric elevation without and with atmospheric refraction, and the zenith angle (degrees)."""
    lat_r, dp_r, hp_r = np.radians(lat), np.radians(q["delta_prime"]), np.radians(q["H_prime"])
    e0 = np.degrees(np.arcsin(np.sin(lat_r) * np.sin(dp_r) + np.cos(lat_r) * np.cos(dp_r) * np.cos(hp_r)))
    visible = e0 >= -(SUN_RADIUS_DEG + ATMOSPHERIC_REFRACTION_AT_SUNRISE_DEG)
    with np.errstate(divide="ignore", invalid="ignore"):
        de = (p_hpa / 1010.0) * (283.0 / (273.0 + temp)) * 1.02 / (60.0 * np.tan(np.radians(e0 + 10.3 / (e0 + 5.11))))
    de = np.where(visible, de, 0.0)
    return {"e0": e0, "delta_e": de, "e": e0 + de, "zenith": 90.0 - (e0 + de)}


def _topocentric_azimuth(q: dict[str, NDArray[np.float64]], lat: NDArray[np.float64]) -> dict[str, NDArray[np.float64]]:
    """3.15: astronomers' azimuth (from south) gamma and navigators' (from north, towards east)."""
    lat_r, dp_r, hp_r = np.radians(lat), np.radians(q["delta_prime"]), np.radians(q["H_prime"])
    gamma = _wrap360(np.degrees(np.arctan2(np.sin(hp_r), np.cos(hp_r) * np.sin(lat_r) - np.tan(dp_r) * np.cos(lat_r))))
    return {"gamma": gamma, "azimuth": _wrap360(gamma + 180.0)}


def _equation_of_time(q: dict[str, NDArray[np.float64]]) -> dict[str, NDArray[np.float64]]:
    """Appendix A.1: the sun's mean longitude M (degrees) and the equation of time (minutes)."""
    M = _wrap360(
        np.polyval([-1.0 / 2000000.0, -1.0 / 15300.0, 1.0 / 49931.0, 0.03032028, 360007.6982779, 280.4664567], q["jme"])
    )
    eot_deg = M - 0.0057183 - q["alpha"] + q["delta_psi"] * np.cos(np.radians(q["epsilon"]))
    return {"M": M, "eot": 4.0 * ((eot_deg + 180.0) % 360.0 - 180.0)}


def _solar_position(q: dict[str, NDArray[np.float64]], dt: NDArray[np.float64]) -> SolarPosition:
    """The :class:`SolarPosition` of the stages' quantities (floats for scalar input)."""

    def out(a: NDArray[np.float64]) -> float | NDArray[np.float64]:
        a = np.asarray(a, dtype=np.float64)
        return float(a) if a.ndim == 0 else a

    return SolarPosition(
        zenith_deg=out(q["zenith"]),
        azimuth_deg=out(q["azimuth"]),
        elevation_deg=out(q["e"]),
        elevation_uncorrected_deg=out(q["e0"]),
        refraction_deg=out(q["delta_e"]),
        declination_deg=out(q["delta_prime"]),
        right_ascension_deg=out(_wrap360(q["alpha_prime"])),
        geocentric_declination_deg=out(q["delta"]),
        geocentric_right_ascension_deg=out(q["alpha"]),
        hour_angle_deg=out(_wrap360(q["H_prime"])),
        equation_of_time_min=out(q["eot"]),
        earth_sun_distance_au=out(q["R"]),
        julian_day=out(q["jd"]),
        delta_t_s=out(dt),
    )


def solar_position(
    when: _dt.datetime | str | Iterable[_dt.datetime | str],
    latitude_deg: float,
    longitude_deg: float,
    elevation_m: float = 0.0,
    pressure_hpa: float = 1013.25,
    temperature_c: float = 12.0,
    delta_t_s: float | None = None,
) -> SolarPosition:
    """The sun's topocentric position at time(s) ``when`` (NREL SPA).

    Parameters
    ----------
    when : datetime, str or iterable of them
        Timezone-aware datetime(s) or ISO 8601 text with a UTC offset. A
        sequence gives array-valued results (one per time).
    latitude_deg, longitude_deg : float
        North and east positive, degrees.
    elevation_m, pressure_hpa, temperature_c : float
        Observer elevation; pressure and temperature for refraction.
    delta_t_s : float or None
        TT - UT in seconds; None uses :func:`delta_t_espenak_meeus` at the
        decimal year of each time.

    Returns
    -------
    SolarPosition
        Below-horizon suns are returned as they are (``above_horizon`` is
        False): whether that is an error is the caller's decision.

    Raises
    ------
    KasumiInputError
        For naive datetimes, unparsable text or out-of-range site values.

    Examples
    --------
    >>> p = solar_position("2003-10-17T12:30:30-07:00", 39.742476, -105.1786,
    ...                    1830.14, 820.0, 11.0, delta_t_s=67.0)
    >>> round(p.zenith_deg, 5), round(p.azimuth_deg, 5)
    (50.11162, 194.34024)
    """
    jd = julian_day(when)
    return spa_julian(jd, latitude_deg, longitude_deg, elevation_m, pressure_hpa, temperature_c, delta_t_s)


def angular_separation_deg(
    zenith1_deg: float | NDArray[np.float64],
    azimuth1_deg: float | NDArray[np.float64],
    zenith2_deg: float | NDArray[np.float64],
    azimuth2_deg: float | NDArray[np.float64],
) -> float | NDArray[np.float64]:
    """Great-circle angle (degrees) between two sky directions given as
    zenith and azimuth in degrees; vectorised (haversine form, accurate for
    small angles).

    Examples
    --------
    >>> round(float(angular_separation_deg(90.0, 0.0, 90.0, 90.0)), 9)
    90.0
    >>> round(float(angular_separation_deg(0.0, 10.0, 0.0, 250.0)), 9)  # both at the zenith
    0.0
    """
    e1 = np.radians(90.0 - np.asarray(zenith1_deg, dtype=np.float64))
    e2 = np.radians(90.0 - np.asarray(zenith2_deg, dtype=np.float64))
    da = np.radians(np.asarray(azimuth2_deg, dtype=np.float64) - np.asarray(azimuth1_deg, dtype=np.float64))
    h = np.sin((e2 - e1) / 2) ** 2 + np.cos(e1) * np.cos(e2) * np.sin(da / 2) ** 2
    out = np.degrees(2 * np.arcsin(np.sqrt(np.clip(h, 0.0, 1.0))))
    return float(out) if out.ndim == 0 else out
