"""
Colour tables
=============

The few colour-science numbers the core uses, as plain data, so that the
core runs on numpy alone inside Blender: the extension does not bundle
colour-science (nor scipy, which colour-science imports eagerly).

- :func:`import_colour`: colour-science, imported with its "Matplotlib related
  API features are not available" warning silenced (the one place the core
  imports ``colour``; only Kasumi's own lines belong on stderr).
- :func:`generate_tables`: read them from colour-science (imports ``colour``).
- :func:`write_tables`: write them to a JSON file, atomically (the extension
  build calls it).
- :func:`tables`: the tables every lookup in the core uses, cached.
- :func:`lookup`: colour-science's lenient name matching (exact, lower case,
  slug, canonical), so names resolve as ``colour.RGB_COLOURSPACES[name]`` does.
- :data:`TABLES_ENV`, :data:`DEFAULT_PATH`, :data:`FORMAT`.

What is in them
---------------
``rgb_to_xyz``: the RGB -> XYZ matrix of every ``colour.RGB_COLOURSPACES``
entry (aliases included); ``cameras``: wavelengths (nm) and (N, 3) values of
every ``colour.MSDS_CAMERA_SENSITIVITIES`` entry; ``colour_version``. JSON
floats round-trip exactly, so a file holds exactly colour-science's values.

Where they come from
--------------------
The first that applies:

1. the ``path`` argument of :func:`tables`;
2. the environment variable ``KASUMI_COLOUR_TABLES`` (a file written by
   :func:`write_tables`);
3. :data:`DEFAULT_PATH`, ``core/data/colour_tables.json``: committed (18 kB),
   so neither the CLI nor Blender imports colour-science (0.6 s) at run time;
4. colour-science itself (only where the file is missing).

So the lookups are the same code in and outside Blender, and a test checks
that the committed file equals colour-science's live values (regenerate it
when colour-science is upgraded). The file is written with::

    python -m core.colour_tables core/data/colour_tables.json

(the extension build writes its staged copy the same way).
"""

from __future__ import annotations

import functools
import json
import os
import re
import sys
import tempfile
import unicodedata
import warnings
from collections.abc import Mapping
from pathlib import Path
from types import ModuleType
from typing import Any, TypedDict, TypeVar

import numpy as np
from numpy.typing import NDArray

from .errors import KasumiInputError, one_line

__all__ = [
    "DEFAULT_PATH",
    "FORMAT",
    "TABLES_ENV",
    "ColourTables",
    "generate_tables",
    "import_colour",
    "lookup",
    "tables",
    "write_tables",
]

TABLES_ENV = "KASUMI_COLOUR_TABLES"
"""Environment variable naming a tables file to use instead of the default sources."""

DEFAULT_PATH = Path(__file__).resolve().parent / "data" / "colour_tables.json"
"""The committed tables file every lookup reads (see the module docstring)."""

FORMAT = 1
"""Version of the file layout."""

_T = TypeVar("_T")


class ColourTables(TypedDict):
    """What :func:`tables` returns (read-only arrays; see the module docstring)."""

    colour_version: str
    rgb_to_xyz: dict[str, NDArray[np.float64]]
    cameras: dict[str, tuple[NDArray[np.float64], NDArray[np.float64]]]


def import_colour() -> ModuleType:
    """The ``colour`` (colour-science) module, imported without its Matplotlib warning.

    Without Matplotlib, importing colour-science prints a three-line
    ``ColourUsageWarning`` ("Matplotlib" related API features are not
    available) on stderr; Kasumi does not plot with colour-science, so the
    warning is filtered while importing (other warnings pass).

    Raises
    ------
    ImportError
        When colour-science is not installed.

    Examples
    --------
    >>> import_colour().__name__
    'colour'
    """
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=r'.*"?Matplotlib"? related API features are not available')
        import colour
    module: ModuleType = colour  # Any where colour-science is not installed (the type checker's venv)
    return module


def generate_tables() -> dict[str, Any]:
    """The tables, read from colour-science (plain lists, ready for JSON).

    Raises
    ------
    ImportError
        When colour-science is not installed.

    Examples
    --------
    >>> t = generate_tables()
    >>> t["format"], len(t["rgb_to_xyz"]["sRGB"]), "Nikon 5100 (NPL)" in t["cameras"]
    (1, 3, True)
    """
    colour = import_colour()
    matrices = {
        str(name): np.asarray(colour.RGB_COLOURSPACES[name].matrix_RGB_to_XYZ, dtype=np.float64).tolist()
        for name in colour.RGB_COLOURSPACES
    }
    cameras: dict[str, dict[str, list[float]]] = {}
    for name in colour.MSDS_CAMERA_SENSITIVITIES:
        msds = colour.MSDS_CAMERA_SENSITIVITIES[name]
        cameras[str(name)] = {
            "wavelengths": np.asarray(msds.wavelengths, dtype=np.float64).tolist(),
            "values": np.asarray(msds.values, dtype=np.float64).tolist(),
        }
    return {"format": FORMAT, "colour_version": str(colour.__version__), "rgb_to_xyz": matrices, "cameras": cameras}


def write_tables(path: str | os.PathLike[str]) -> Path:
    """Write :func:`generate_tables` to ``path`` as JSON (atomically: a temporary file, then rename).

    Missing parent folders are created. Returns the path.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    text = json.dumps(generate_tables(), allow_nan=False, separators=(",", ":"))
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(text + "\n")
        os.chmod(tmp, 0o644)  # mkstemp makes it owner-only; the file ships in the extension
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def tables(path: str | os.PathLike[str] | None = None) -> ColourTables:
    """The colour tables (see the module docstring for the sources, first match wins).

    Returns
    -------
    dict
        ``colour_version`` (str), ``rgb_to_xyz`` {name: (3, 3) array},
        ``cameras`` {name: (wavelengths (N,), values (N, 3))}; arrays are
        read-only and the dict is cached per source: do not modify it.

    Raises
    ------
    KasumiInputError
        The file is missing or invalid, or there is no file and
        colour-science is not installed.
    """
    return _load(_source(path))


def _source(path: str | os.PathLike[str] | None) -> str | None:
    """The tables file to read, or None for colour-science itself."""
    if path is not None:
        return str(path)
    env = os.environ.get(TABLES_ENV)
    if env:
        return env
    return str(DEFAULT_PATH) if DEFAULT_PATH.is_file() else None


@functools.lru_cache(maxsize=8)
def _load(source: str | None) -> ColourTables:
    if source is None:
        try:
            raw = generate_tables()
        except ImportError:
            raise KasumiInputError(
                f"colour tables unavailable: no {DEFAULT_PATH.parent.name}/{DEFAULT_PATH.name} "
                f"(built into the extension), no ${TABLES_ENV} and colour-science is not installed"
            ) from None
        return _parse(raw, "colour-science")
    try:
        raw = json.loads(Path(source).read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise KasumiInputError(f"cannot read the colour tables {source}: {one_line(exc)}") from None
    return _parse(raw, source)


def _parse(raw: Any, source: str) -> ColourTables:
    """Lists -> read-only float64 arrays, with the shapes checked."""
    try:
        if raw["format"] != FORMAT:
            raise ValueError(f"format {raw['format']!r}, expected {FORMAT}")
        matrices = {str(k): _frozen(v, (3, 3)) for k, v in raw["rgb_to_xyz"].items()}
        cameras = {
            str(k): (_frozen(v["wavelengths"], (-1,)), _frozen(v["values"], (-1, 3))) for k, v in raw["cameras"].items()
        }
        version = str(raw["colour_version"])
    except (KeyError, TypeError, ValueError, AttributeError) as exc:
        raise KasumiInputError(f"invalid colour tables {source}: {one_line(exc)}") from None
    return {"colour_version": version, "rgb_to_xyz": matrices, "cameras": cameras}


def _frozen(values: Any, shape: tuple[int, ...]) -> NDArray[np.float64]:
    a = np.array(values, dtype=np.float64)
    if a.ndim != len(shape) or any(s not in (-1, n) for s, n in zip(shape, a.shape, strict=True)):
        raise ValueError(f"shape {a.shape}, expected {shape}")
    a.flags.writeable = False
    return a


def _slugify(value: str) -> str:
    """colour-science's ``slugify`` (ASCII, lower case, runs of spaces/dashes -> '-')."""
    value = unicodedata.normalize("NFKD", str(value)).encode("ascii", "ignore").decode("ascii")
    value = re.sub(r"[^\w\s-]", "", value.lower())
    return re.sub(r"[-\s]+", "-", value).strip("-_")


def lookup(mapping: Mapping[str, _T], name: object) -> _T:
    """``mapping[name]`` matched like colour-science's ``CanonicalMapping``.

    Tries the exact key, then ``str(name).lower()`` against the lower-case
    keys, then ``name`` against the slugified keys and the canonical ones
    (slug without '-' and '_').

    Raises
    ------
    KeyError
        No key matches.

    Examples
    --------
    >>> m = {"ITU-R BT.709": 1, "sRGB": 2}
    >>> lookup(m, "srgb"), lookup(m, "itu-r-bt709"), lookup(m, "iturbt709")
    (2, 1, 1)
    """
    if isinstance(name, str) and name in mapping:
        return mapping[name]
    keys = list(mapping)
    variants = (
        ({str(k).lower(): k for k in keys}, str(name).lower()),
        ({_slugify(k): k for k in keys}, name),
        ({re.sub("-|_", "", _slugify(k)): k for k in keys}, name),
    )
    for index, key in variants:
        if isinstance(key, str) and key in index:
            return mapping[index[key]]
    raise KeyError(name)


if __name__ == "__main__":  # python -m core.colour_tables PATH
    if len(sys.argv) != 2:
        sys.exit("usage: python -m core.colour_tables PATH")
    print(write_tables(sys.argv[1]))
