"""
Camera spectral sensitivities
=============================

The q_c(lambda) of Eq. 3: relative RGB spectral sensitivities of a camera.

- :class:`CameraSensitivity`: wavelengths (nm), (N, 3) sensitivities, name, source.
- :func:`load_camera`: by shipped name (default :data:`DEFAULT_CAMERA`, the
  Canon EOS 5D the paper's photos were taken with), by colour-science name
  (``colour.MSDS_CAMERA_SENSITIVITIES``, read through
  :func:`core.colour_tables.tables` so no colour-science is needed at run
  time) or from a user CSV
  ``wavelength_nm,r,g,b``.
- :func:`list_cameras`: every name :func:`load_camera` accepts.
- :func:`read_camera_csv`: read and validate a CSV.

Shipped data (``core/scattering/data/``, provenance in ``data/PROVENANCE.md``):
AcademySoftwareFoundation/rawtoaces-data (Apache-2.0) and the NPL Nikon D5100
measurement (Darrodi et al. 2015) as shipped by colour-science.

References
----------
- Morales et al., Eq. 3 (the paper used Kawakami et al. 2013's estimate of q_c).
- rawtoaces-data, https://github.com/AcademySoftwareFoundation/rawtoaces-data
- M. M. Darrodi, G. Finlayson, T. Goodman, M. Mackiewicz, "Reference data set
  for camera spectral sensitivity estimation", JOSA A 32(3):381, 2015.
"""

from __future__ import annotations

import csv
import functools
import io
import os
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, TypeAlias

import numpy as np

from ..colour_tables import tables
from ..errors import KasumiError, KasumiInputError
from . import constants as C

if TYPE_CHECKING:
    from numpy.typing import ArrayLike, NDArray

__all__ = [
    "DATA_DIR",
    "DEFAULT_CAMERA",
    "SHIPPED_CAMERAS",
    "CameraSensitivity",
    "list_cameras",
    "load_camera",
    "read_camera_csv",
]

DATA_DIR = Path(__file__).resolve().parent / "data"
"""Folder of the shipped sensitivity CSVs."""

DEFAULT_CAMERA = "Canon EOS 5D"
"""The paper's camera (its sky images were taken with a Canon EOS 5D)."""

SHIPPED_CAMERAS = {
    "Canon EOS 5D": "rawtoaces_Canon_EOS_5D_380_780_5.csv",
    "Canon EOS 5D Mark II": "rawtoaces_Canon_EOS_5D_Mark_II_380_780_5.csv",
    "Canon EOS 5D Mark III": "rawtoaces_Canon_EOS_5D_Mark_III_380_780_5.csv",
    "Canon EOS 600D": "rawtoaces_Canon_EOS_600D_380_780_5.csv",
    "Canon EOS R5": "rawtoaces_Canon_EOS_R5_380_780_5.csv",
    "Nikon D700": "rawtoaces_Nikon_D700_380_780_5.csv",
    "Nikon D5100": "rawtoaces_Nikon_D5100_380_780_5.csv",
    "Nikon D7000": "rawtoaces_Nikon_D7000_380_780_5.csv",
    "Nikon D850": "rawtoaces_Nikon_D850_380_780_5.csv",
    "Sony ILCE-7M3": "rawtoaces_Sony_ILCE-7M3_380_780_5.csv",
    "Nikon D5100 (NPL)": "colour_science_Nikon_5100_NPL_Darrodi2015_380_780_5nm.csv",
}
"""Shipped camera name -> CSV file in :data:`DATA_DIR`."""


@dataclass(frozen=True)
class CameraSensitivity:
    """Relative RGB spectral sensitivity of a camera.

    Attributes
    ----------
    wavelengths_nm : ndarray, (N,) float64
        Strictly increasing wavelengths covering 380-780 nm.
    rgb : ndarray, (N, 3) float64
        Non-negative relative sensitivities of the R, G, B channels.
    name : str
    source : str
        Where the data comes from (file, licence, notes).
    """

    wavelengths_nm: NDArray[np.float64]
    rgb: NDArray[np.float64]
    name: str
    source: str = ""

    def resample(self, wavelengths_nm: ArrayLike) -> NDArray[np.float64]:
        """Linear interpolation of the sensitivities at ``wavelengths_nm``
        (zero outside the tabulated range), shape (M, 3), float64."""
        w = np.asarray(wavelengths_nm, dtype=np.float64)
        return np.stack(
            [np.interp(w, self.wavelengths_nm, self.rgb[:, c], left=0.0, right=0.0) for c in range(3)], axis=-1
        )

    def key(self) -> tuple[str, bytes, bytes]:
        """Hashable identity (name + data digest) for caches."""
        return (self.name, self.wavelengths_nm.tobytes(), self.rgb.tobytes())


CameraSpec: TypeAlias = "str | os.PathLike[str] | CameraSensitivity | None"
"""What :func:`load_camera` accepts: a name, a CSV path, a loaded camera, or None (the default)."""


def _validate(w: NDArray[np.float64], rgb: NDArray[np.float64], origin: str, *, require_coverage: bool = True) -> None:
    if w.ndim != 1 or rgb.shape != (w.shape[0], 3):
        raise KasumiInputError(f"{origin}: expected columns wavelength_nm,r,g,b")
    if w.size < 2:
        raise KasumiInputError(f"{origin}: needs at least two wavelength rows")
    if not (np.all(np.isfinite(w)) and np.all(np.isfinite(rgb))):
        raise KasumiInputError(f"{origin}: contains NaN or infinite values")
    if np.any(np.diff(w) <= 0):
        raise KasumiInputError(f"{origin}: wavelengths must be strictly increasing (sort the rows, remove duplicates)")
    if np.any(rgb < 0):
        raise KasumiInputError(f"{origin}: sensitivities must be non-negative")
    if w[0] < 100 or w[-1] > 5000:
        raise KasumiInputError(f"{origin}: wavelengths must be in nanometres (e.g. 380...780)")
    if require_coverage and (w[0] > C.WAVELENGTH_MIN_NM or w[-1] < C.WAVELENGTH_MAX_NM):
        raise KasumiInputError(
            f"{origin}: covers {w[0]:g}-{w[-1]:g} nm but must cover "
            f"{C.WAVELENGTH_MIN_NM:g}-{C.WAVELENGTH_MAX_NM:g} nm (pad with zeros if the sensor is blind there)"
        )
    inside = (w >= C.WAVELENGTH_MIN_NM) & (w <= C.WAVELENGTH_MAX_NM)
    if np.any(rgb[inside].max(axis=0) <= 0) if inside.any() else True:
        raise KasumiInputError(f"{origin}: a channel has zero sensitivity over 380-780 nm")


def read_camera_csv(
    path: str | os.PathLike[str], name: str | None = None, source: str | None = None
) -> CameraSensitivity:
    """Read a ``wavelength_nm,r,g,b`` CSV (``#`` comment lines allowed).

    The header row is optional; when present it must name the four columns
    in that order.

    Raises
    ------
    KasumiInputError
        Unreadable file, wrong columns, non-monotone wavelengths, negative or
        non-finite values, or a range not covering 380-780 nm.
    """
    p = Path(path)
    if not p.is_file():
        raise KasumiInputError(f"{p}: no such camera sensitivity file (expected a CSV wavelength_nm,r,g,b)")
    try:
        text = p.read_text(encoding="utf-8-sig")
    except (OSError, UnicodeDecodeError) as exc:
        raise KasumiInputError(f"{p}: cannot read ({type(exc).__name__}); expected a UTF-8 CSV") from None
    comments: list[str] = []
    rows: list[list[float] | None] = []  # None: the header row
    for lineno, row in enumerate(csv.reader(io.StringIO(text)), start=1):
        if not row or not "".join(row).strip():
            continue
        if row[0].lstrip().startswith("#"):
            comments.append(",".join(row).lstrip("# ").strip())
            continue
        cells = [c.strip() for c in row]
        if not rows and not _is_number(cells[0]):
            if [c.lower() for c in cells[:4]] != ["wavelength_nm", "r", "g", "b"] or len(cells) != 4:
                raise KasumiInputError(f"{p}: header {','.join(cells)!r} must be 'wavelength_nm,r,g,b'")
            rows.append(None)
            continue
        if len(cells) != 4:
            raise KasumiInputError(f"{p}:{lineno}: expected 4 columns wavelength_nm,r,g,b, got {len(cells)}")
        try:
            rows.append([float(c) for c in cells])
        except ValueError:
            raise KasumiInputError(f"{p}:{lineno}: non-numeric value in {','.join(cells)!r}") from None
    data = np.array([r for r in rows if r is not None], dtype=np.float64).reshape(-1, 4)
    _validate(data[:, 0], data[:, 1:], str(p))
    return CameraSensitivity(
        data[:, 0].copy(),
        np.ascontiguousarray(data[:, 1:]),
        name or p.stem,
        source or (comments[0] if comments else f"user CSV {p}"),
    )


def _is_number(s: str) -> bool:
    try:
        float(s)
    except ValueError:
        return False
    return True


def _colour_cameras() -> dict[str, tuple[NDArray[np.float64], NDArray[np.float64]]]:
    """colour-science's cameras {name: (wavelengths, values)} from :func:`core.colour_tables.tables`, or {}."""
    try:
        return tables()["cameras"]
    except KasumiError:  # no tables and no colour-science: the shipped cameras only
        return {}


def _colour_names() -> list[str]:
    return list(_colour_cameras())


def list_cameras() -> list[str]:
    """Names accepted by :func:`load_camera` (shipped first, then colour-science's).

    Examples
    --------
    >>> list_cameras()[0]
    'Canon EOS 5D'
    """
    names = list(SHIPPED_CAMERAS)
    names += [n for n in _colour_names() if n not in names]
    return names


@functools.lru_cache(maxsize=32)
def _load_named(name: str) -> CameraSensitivity:
    if name in SHIPPED_CAMERAS:
        cam = read_camera_csv(DATA_DIR / SHIPPED_CAMERAS[name], name=name)
        src = cam.source
        if name in ("Canon EOS 5D", "Canon EOS 5D Mark II"):
            src += "; note: values below ~390 nm look extrapolated (a linear ramp to 380 nm)"
        return CameraSensitivity(cam.wavelengths_nm, cam.rgb, name, src)
    w, rgb = _colour_cameras()[name]
    w, rgb = np.array(w, dtype=np.float64), np.array(rgb, dtype=np.float64)
    _validate(w, rgb, f"colour-science camera {name!r}", require_coverage=False)
    src = f"colour-science {tables()['colour_version']} MSDS_CAMERA_SENSITIVITIES[{name!r}]"
    if w[0] > C.WAVELENGTH_MIN_NM or w[-1] < C.WAVELENGTH_MAX_NM:
        # Sensitivity outside the measured band is unknown; treating it as zero
        # is the only assumption that does not invent signal.
        src += f"; measured {w[0]:g}-{w[-1]:g} nm, taken as zero outside"
    return CameraSensitivity(w, rgb, name, src)


def load_camera(name_or_csv: CameraSpec = DEFAULT_CAMERA) -> CameraSensitivity:
    """Load a camera's spectral sensitivities.

    Parameters
    ----------
    name_or_csv : str, path-like or CameraSensitivity
        A shipped name (see :func:`list_cameras`; matching ignores case), a
        colour-science camera name, or the path of a ``wavelength_nm,r,g,b``
        CSV. ``None`` means :data:`DEFAULT_CAMERA`.

    Raises
    ------
    KasumiInputError
        Unknown name or invalid CSV.

    Examples
    --------
    >>> cam = load_camera()
    >>> cam.name, cam.rgb.shape
    ('Canon EOS 5D', (81, 3))
    """
    if isinstance(name_or_csv, CameraSensitivity):
        return name_or_csv
    if name_or_csv is None:
        name_or_csv = DEFAULT_CAMERA
    s = str(name_or_csv)
    # Shipped names first, so the common case never needs the colour tables
    # (colour-science's cameras; :mod:`core.colour_tables`).
    shipped = {n.lower(): n for n in SHIPPED_CAMERAS}
    if s.lower() in shipped:
        return _load_named(shipped[s.lower()])
    p = Path(s)
    if p.suffix.lower() in (".csv", ".txt") or p.exists():
        return read_camera_csv(p)
    names = list_cameras()
    lower = {n.lower(): n for n in names}
    if s in names or s.lower() in lower:
        return _load_named(s if s in names else lower[s.lower()])
    raise KasumiInputError(f"unknown camera {s!r}; use one of: {', '.join(names)}, or a CSV file wavelength_nm,r,g,b")
