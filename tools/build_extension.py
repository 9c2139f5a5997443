"""
Build the installable Kasumi extension zips (per platform and Blender line)
==========================================================================

``./dev.sh build`` (``.venv/bin/python tools/build_extension.py``) writes, for
each platform, one zip per Blender Python line:

=============  ===========  ==========================  ===============================
line           Python       accepted by                 manifest
=============  ===========  ==========================  ===============================
``blender4``   3.11         Blender 4.2 LTS - 5.0       min 4.2.0, max 5.1.0 (exclusive)
``blender5``   3.13         Blender 5.1 and later       min 5.1.0 (5.x refuses wheels of
                                                        another Python on its own)
=============  ===========  ==========================  ===============================

so no Blender ever accepts a zip whose wheels do not match its Python.

Steps:

1. download the run-time wheels for each platform and line with ``pip download
   --only-binary=:all: --python-version=X.Y --platform=TAG`` into
   ``build/wheels-cache/<platform>/`` (kept between runs; OpenCV's wheel is
   abi3, so both lines share one file). Versions are the pins of
   ``requirements/core311.txt`` / ``core313.txt``. Bundled: OpenCV and
   OpenEXR only. Not bundled: numpy (Blender ships it), scipy (a test oracle:
   the core's fitter is numpy), colour-science and its imageio/pillow (the
   colour data the core needs is precomputed into ``core/data/colour_tables.json``
   at build time, step 2);
2. stage the package in ``build/extension/<line>/kasumi/``: the manifest (with
   ``platforms``, ``wheels``, ``blender_version_min``/``max`` added),
   ``__init__.py`` (from ``addon/extension_init.py``), ``addon/`` (its
   sub-packages ``ui/``, ``pipeline/``, ``sky/``, ``compositor/`` and
   ``batch.py``, the script pipelines call as ``addon/batch.py``) and ``core/``
   without the developer-only parts (:data:`DEV_ONLY`), the colour tables and
   ``wheels/``; the build stops when a file of :data:`REQUIRED` is missing;
3. ``blender_ext.py build --split-platforms`` with the ``blender_ext.py`` of a
   bpy of that line (bpy 4.5 for ``blender4``, bpy 5.3 for ``blender5``, found
   in ``.venv`` / ``.venv-bpy53`` or ``$KASUMI_BPY53_PYTHON``), then
   ``blender_ext.py validate`` on every zip with the same interpreter. The zips
   land in ``dist/`` as ``kasumi-<version>-<line>-<platform>.zip`` and the tool
   prints each one's size, what dominates it and the Blender versions it accepts.

Options: ``--platform NAME`` and ``--line NAME`` (repeatable; default all),
``--output-dir``, ``--cache-dir``, ``--offline`` (use only cached wheels),
``--json`` (one summary object per zip on stdout).
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import glob
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import zipfile
from collections.abc import Iterator
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

SIZE_LIMIT_MB = 70.0
"""Largest zip the project accepts (issue 8); the build fails above it."""


@dataclasses.dataclass(frozen=True)
class Line:
    """One Blender Python line: the Blenders a zip serves and how to build it."""

    name: str
    python: str
    pins: str
    blender_min: str
    blender_max: str | None
    blenders: str
    validator_env: str
    validator_default: str


LINES = {
    "blender4": Line(
        "blender4",
        "3.11",
        "core311.txt",
        "4.2.0",
        "5.1.0",
        "Blender 4.2 LTS, 4.5 LTS and 5.0",
        "KASUMI_BPY45_PYTHON",
        ".venv/bin/python",
    ),
    "blender5": Line(
        "blender5",
        "3.13",
        "core313.txt",
        "5.1.0",
        None,
        "Blender 5.1, 5.2, 5.3 and later 5.x on Python 3.13",
        "KASUMI_BPY53_PYTHON",
        ".venv-bpy53/bin/python",
    ),
}

RUNTIME_PACKAGES = {
    # bundled distribution: the pin it takes its version from
    "opencv-python-headless": "opencv-contrib-python-headless",
    "OpenEXR": "OpenEXR",
    "rawpy": "rawpy",
    "lensfunpy": "lensfunpy",
}
"""What the extension bundles (each depends only on numpy, which Blender ships).
OpenCV: the main-modules wheel of the same OpenCV release as the pinned contrib
wheel; Kasumi uses no contrib module (the clean-room tests run the whole
estimate on it), and it is about 6-10 MB smaller per platform. rawpy (LibRaw)
decodes camera RAW files, lensfunpy carries lens profiles."""

OPTIONAL_PACKAGES = frozenset({"rawpy", "lensfunpy"})
"""Bundled where PyPI has a wheel for the platform; elsewhere the feature says
in one line that it needs the package (rawpy 0.28 has no macOS-Intel wheel)."""

DEV_ONLY = ("addon/devload.py",)
"""Repository paths inside addon/ or core/ that never ship: the developer loader (benchmarks live outside both)."""

PLATFORM_TAGS = {
    "linux-x64": ["manylinux_2_28_x86_64", "manylinux_2_17_x86_64", "manylinux2014_x86_64"],
    "windows-x64": ["win_amd64"],
    "macos-arm64": ["macosx_12_0_arm64", "macosx_11_0_arm64"],
    "macos-x64": ["macosx_11_0_x86_64", "macosx_10_13_x86_64", "macosx_12_0_x86_64"],
}
"""pip platform tags per Blender platform, preferred first (Blender 4.2+: glibc
2.28, macOS 11.2+; opencv 4.10 ships Intel-mac wheels for macOS 12+ only)."""

REQUIRED = (
    "__init__.py",
    "addon/__init__.py",
    "addon/batch.py",
    "addon/compat.py",
    "addon/compositor/__init__.py",
    "addon/pipeline/__init__.py",
    "addon/pipeline/run.py",
    "addon/sky/__init__.py",
    "addon/ui/__init__.py",
    "core/__init__.py",
    "core/io/verify.py",
)
"""Files every zip must carry: the registration, the batch script and the package its steps live in."""

EXCLUDE = shutil.ignore_patterns("__pycache__", "*.pyc", ".pytest_cache", "*.part", "*.part.exr", "colour_tables.json")


def _norm(name: str) -> str:
    return re.sub(r"[-_.]+", "_", name).lower()


def read_pins(path: Path) -> dict[str, str]:
    """``{normalised name: version}`` of the ``name==version`` lines."""
    pins = {}
    for raw in path.read_text(encoding="utf-8").splitlines():
        m = re.match(r"^([A-Za-z0-9_.\-]+)==([^\s;]+)", raw.split("#", 1)[0].strip())
        if m:
            pins[_norm(m.group(1))] = m.group(2)
    return pins


def validator_python(line: Line) -> str:
    """A Python of ``line`` with a bpy whose ``blender_ext.py`` builds and validates its zips."""
    py = os.environ.get(line.validator_env) or str(ROOT / line.validator_default)
    if not Path(py).exists():
        raise SystemExit(
            f"error: {line.name} zips need a Python {line.python} with bpy for blender_ext.py: "
            f"{py} does not exist (run ./dev.sh setup, or set {line.validator_env})"
        )
    return py


def blender_ext_cli(python: str) -> Path:
    """``blender_ext.py`` shipped inside the bpy module of ``python``."""
    code = (
        "import importlib.util as u; s = u.find_spec('bpy'); "
        "print(list(s.submodule_search_locations)[0] if s and s.submodule_search_locations else '')"
    )
    base = subprocess.run([python, "-c", code], capture_output=True, text=True, timeout=120).stdout.strip()
    if not base:
        raise SystemExit(f"error: {python} has no bpy module; run ./dev.sh setup")
    hits = sorted(Path(base).glob("*/scripts/addons_core/bl_pkg/cli/blender_ext.py"))
    if not hits:
        raise SystemExit(f"error: blender_ext.py not found under {base}")
    return hits[-1]


def _wheel_fields(path: Path) -> tuple[str, str, str]:
    """``(normalised name, version, python tag)`` of a wheel file name."""
    parts = path.name[:-4].split("-")
    return _norm(parts[0]), parts[1], parts[-3]


def _cached(cache: Path, name: str, version: str, python: str) -> list[Path]:
    tags = {f"cp{python.replace('.', '')}", "cp37", "py3"}  # cp37 = abi3 wheels
    hits = []
    for p in map(Path, glob.glob(str(cache / "*.whl"))):
        n, v, py = _wheel_fields(p)
        if n == _norm(name) and v == version and tags & set(py.split(".")):
            hits.append(p)
    return hits


def _download(cache: Path, platform: str, pkg: str, version: str, python: str, optional: bool = False) -> None:
    cmd = [
        sys.executable,
        "-m",
        "pip",
        "download",
        "--disable-pip-version-check",
        "-q",
        "--no-deps",
        "--only-binary=:all:",
        f"--python-version={python}",
        "--implementation=cp",
        "--dest",
        str(cache),
    ]
    cmd += [f"--platform={tag}" for tag in PLATFORM_TAGS[platform]] + [f"{pkg}=={version}"]
    print(f"  downloading {pkg}=={version} for {platform}, Python {python}", file=sys.stderr, flush=True)
    if subprocess.run(cmd, stderr=subprocess.DEVNULL if optional else None).returncode != 0 and not optional:
        raise SystemExit(
            f"error: pip could not download {pkg}=={version} for {platform} and Python {python} "
            f"(tags {', '.join(PLATFORM_TAGS[platform])}); see pip's message above"
        )


def fetch_wheels(line: Line, platform: str, cache_root: Path, offline: bool = False) -> list[Path]:
    """The run-time wheels of one line and platform, downloading those not in the cache."""
    pins = read_pins(ROOT / "requirements" / line.pins)
    cache = cache_root / platform
    cache.mkdir(parents=True, exist_ok=True)
    wheels = []
    for pkg, pinned in RUNTIME_PACKAGES.items():
        version = pins.get(_norm(pinned))
        if version is None:
            raise SystemExit(f"error: {pinned} has no pin in requirements/{line.pins}")
        hit = _cached(cache, pkg, version, line.python)
        if not hit and not offline:
            _download(cache, platform, pkg, version, line.python, optional=pkg in OPTIONAL_PACKAGES)
            hit = _cached(cache, pkg, version, line.python)
        if not hit and pkg in OPTIONAL_PACKAGES:
            print(
                f"  note: no {pkg}=={version} wheel for {platform} / Python {line.python}; the zip goes without it",
                file=sys.stderr,
                flush=True,
            )
            continue
        if not hit:
            where = f"in {cache} (drop --offline)" if offline else f"left by pip in {cache}"
            raise SystemExit(f"error: no {pkg}=={version} wheel for {platform} / Python {line.python} {where}")
        wheels.append(sorted(hit)[-1])
    return wheels


def _toml_list(items) -> str:
    return "[" + ", ".join(f'"{i}"' for i in items) + "]"


def _manifest(line: Line, platforms: list[str], names: list[str]) -> str:
    text = (ROOT / "blender_manifest.toml").read_text(encoding="utf-8")
    text = re.sub(r"^blender_version_min\s*=.*$", f'blender_version_min = "{line.blender_min}"', text, flags=re.M)
    extra = f'blender_version_max = "{line.blender_max}"\n' if line.blender_max else ""
    extra += f"platforms = {_toml_list(platforms)}\nwheels = {_toml_list('./wheels/' + n for n in sorted(names))}\n"
    i = text.index("\n[")  # top-level keys must come before the first [table]
    return text[: i + 1] + extra + text[i + 1 :]


def write_colour_tables(path: Path) -> None:
    """Precompute the colour-science data the core needs inside Blender."""
    code = "import sys; from core.colour_tables import write_tables; write_tables(sys.argv[1])"
    proc = subprocess.run([sys.executable, "-c", code, str(path)], cwd=str(ROOT), capture_output=True, text=True)
    if proc.returncode != 0 or not path.is_file():
        raise SystemExit(f"error: precomputing the colour tables failed: {proc.stderr.strip()[-800:]}")


def stage(stage_dir: Path, line: Line, platforms: list[str], wheels: dict[str, list[Path]]) -> Path:
    """Lay out the package of one line; returns its folder."""
    if stage_dir.exists():
        shutil.rmtree(stage_dir)
    pkg = stage_dir / "kasumi"
    (pkg / "wheels").mkdir(parents=True)
    shutil.copy2(ROOT / "addon" / "extension_init.py", pkg / "__init__.py")
    shutil.copytree(ROOT / "addon", pkg / "addon", ignore=EXCLUDE)
    shutil.copytree(ROOT / "core", pkg / "core", ignore=EXCLUDE)
    for rel in DEV_ONLY:
        target = pkg / rel
        shutil.rmtree(target) if target.is_dir() else target.unlink(missing_ok=True)
    missing = [rel for rel in REQUIRED if not (pkg / rel).is_file()]
    if missing:
        raise SystemExit(f"error: the staged package lacks {', '.join(missing)}; is the checkout complete?")
    (pkg / "core" / "data").mkdir(exist_ok=True)
    write_colour_tables(pkg / "core" / "data" / "colour_tables.json")
    names = []
    for plat in platforms:
        for w in wheels[plat]:
            if w.name not in names:
                shutil.copy2(w, pkg / "wheels" / w.name)
                names.append(w.name)
    (pkg / "blender_manifest.toml").write_text(_manifest(line, platforms, names), encoding="utf-8")
    return pkg


def zip_name(version: str, line: str, platform: str) -> str:
    """``kasumi-<version>-<blender4|blender5>-<platform>.zip``, the platform spelled as in the manifest.

    One spelling everywhere (manifest, ``--platform``, file name and docs): ``linux-x64``, not the
    ``linux_x64`` that Blender's own ``--split-platforms`` build writes into its temporary names.

    >>> zip_name("0.2.0", "blender4", "linux-x64")
    'kasumi-0.2.0-blender4-linux-x64.zip'
    """
    return f"kasumi-{version}-{line}-{platform}.zip"


def zip_report(path: Path, line: Line) -> dict:
    """Size, the largest parts and the Blender versions a built zip accepts."""
    parts: dict[str, int] = {}
    with zipfile.ZipFile(path) as z:
        for info in z.infolist():
            segs = info.filename.split("/")
            key = segs[1] if segs[0] == "wheels" and len(segs) > 1 else "kasumi (add-on + core)"
            key = re.sub(r"-\d[^-]*-.*$", "", key)
            parts[key] = parts.get(key, 0) + info.compress_size
    top = sorted(parts.items(), key=lambda kv: -kv[1])
    accepts = f">= {line.blender_min}" + (f", < {line.blender_max}" if line.blender_max else "")
    without = sorted(p for p in OPTIONAL_PACKAGES if _norm(p) not in {_norm(k) for k in parts})
    return {
        "zip": str(path),
        "size_mb": round(path.stat().st_size / 1e6, 2),
        "line": line.name,
        "python": line.python,
        "blender": accepts,
        "blenders": line.blenders,
        "parts_mb": {k: round(v / 1e6, 2) for k, v in top},
        "without": without,
    }


@contextlib.contextmanager
def _staging_lock(stage_dir: Path) -> Iterator[None]:
    """Hold ``<stage_dir>.lock`` while a line is staged and zipped: two builds of one line at once (two test
    workers) would otherwise empty each other's staging folder (a FileNotFoundError half-way)."""
    stage_dir.parent.mkdir(parents=True, exist_ok=True)
    try:
        import fcntl
    except ImportError:  # Windows: no advisory locks; builds of one line there run one at a time
        yield
        return
    with open(stage_dir.with_suffix(".lock"), "w") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


def build_line(line: Line, platforms: list[str], output_dir: Path, cache_dir: Path, offline: bool) -> list[dict]:
    """Build, rename and validate the zips of one line (one build of a line at a time: :func:`_staging_lock`)."""
    stage_dir = ROOT / "build" / "extension" / line.name
    with _staging_lock(stage_dir):
        return _build_line(line, platforms, output_dir, cache_dir, offline, stage_dir)


def _build_line(
    line: Line, platforms: list[str], output_dir: Path, cache_dir: Path, offline: bool, stage_dir: Path
) -> list[dict]:
    python = validator_python(line)
    cli = blender_ext_cli(python)
    wheels = {p: fetch_wheels(line, p, cache_dir, offline) for p in platforms}
    pkg = stage(stage_dir, line, platforms, wheels)
    version = re.search(r'^version\s*=\s*"([^"]+)"', (pkg / "blender_manifest.toml").read_text(), re.M).group(1)
    reports = []
    with tempfile.TemporaryDirectory(prefix="kasumi_build_") as tmp:
        cmd = [python, str(cli), "build", "--source-dir", str(pkg), "--output-dir", tmp, "--split-platforms"]
        if subprocess.run(cmd, stdout=sys.stderr).returncode != 0:
            raise SystemExit(f"error: blender_ext.py build failed for {line.name} (see above)")
        for plat in platforms:
            made = Path(tmp) / f"kasumi-{version}-{plat.replace('-', '_')}.zip"
            if not made.is_file():
                raise SystemExit(f"error: expected {made.name}; the build wrote {sorted(os.listdir(tmp))}")
            final = output_dir / zip_name(version, line.name, plat)
            if subprocess.run([python, str(cli), "validate", str(made)], stdout=sys.stderr).returncode != 0:
                raise SystemExit(f"error: {made.name} ({line.name}) did not validate (see above)")
            shutil.move(str(made), final)
            reports.append(zip_report(final, line))
    return reports


def _print_report(r: dict) -> None:
    parts = ", ".join(f"{k} {v:.1f}" for k, v in list(r["parts_mb"].items())[:4])
    without = f"; without {', '.join(r['without'])} (no wheel)" if r["without"] else ""
    print(
        f"built {r['zip']} ({r['size_mb']:.1f} MB; {parts} MB{without}) for {r['blenders']} "
        f"[blender {r['blender']}, Python {r['python']}]",
        flush=True,
    )


def build(
    platforms: list[str], lines: list[str], output_dir: Path, cache_dir: Path, offline: bool = False
) -> list[dict]:
    output_dir.mkdir(parents=True, exist_ok=True)
    reports = []
    for name in lines:
        reports += build_line(LINES[name], platforms, output_dir, cache_dir, offline)
    too_big = [r for r in reports if r["size_mb"] > SIZE_LIMIT_MB]
    if too_big:
        raise SystemExit(
            "error: over the "
            + f"{SIZE_LIMIT_MB:g} MB limit: "
            + ", ".join(f"{Path(r['zip']).name} {r['size_mb']} MB" for r in too_big)
        )
    return reports


def main(argv=None) -> int:
    p = argparse.ArgumentParser(
        description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument(
        "--platform",
        action="append",
        choices=sorted(PLATFORM_TAGS),
        help="build only this platform (repeatable; default: all)",
    )
    p.add_argument(
        "--line", action="append", choices=sorted(LINES), help="build only this Blender line (repeatable; default: all)"
    )
    p.add_argument("--output-dir", type=Path, default=ROOT / "dist")
    p.add_argument("--cache-dir", type=Path, default=ROOT / "build" / "wheels-cache")
    p.add_argument("--offline", action="store_true", help="use only wheels already in the cache")
    p.add_argument("--json", action="store_true", help="print one JSON object per zip instead of a line")
    a = p.parse_args(argv)
    reports = build(
        a.platform or list(PLATFORM_TAGS),
        a.line or list(LINES),
        a.output_dir.resolve(),
        a.cache_dir.resolve(),
        a.offline,
    )
    for r in reports:
        print(json.dumps(r)) if a.json else _print_report(r)
    return 0


if __name__ == "__main__":
    sys.exit(main())
