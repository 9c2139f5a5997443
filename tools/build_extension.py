"""
Build the installable Kasumi extension zips (one per platform)
==============================================================

``./dev.sh build`` (``.venv/bin/python tools/build_extension.py``) does:

1. stage the package in ``build/extension/kasumi/``: ``blender_manifest.toml``
   (with ``platforms`` and ``wheels`` added), ``__init__.py`` (from
   ``addon/extension_init.py``), ``addon/``, ``core/`` and ``wheels/``;
2. download the wheels the core needs at run time for each platform with
   ``pip download --only-binary=:all: --python-version=3.11 --platform=TAG``
   into ``build/wheels-cache/<platform>/`` (kept between runs; a wheel that
   is already there is not fetched again). The versions are the pins of
   ``requirements/core.txt``. numpy is not bundled: Blender ships it;
3. ``blender_ext.py build --split-platforms`` (the CLI inside the bpy
   module, so no Blender binary is needed), then ``blender_ext.py validate``
   on every zip. The zips land in ``dist/``.

Options: ``--platform NAME`` (repeatable; default all four), ``--output-dir``,
``--cache-dir``, ``--offline`` (use only cached wheels).
"""

from __future__ import annotations

import argparse
import glob
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

RUNTIME_PACKAGES = (
    "scipy",
    "opencv-contrib-python-headless",
    "OpenEXR",
    "colour-science",
    "imageio",
    "pillow",
    "typing_extensions",
)
"""Distributions the core imports at run time inside Blender (with their
dependencies, as Blender requires complete wheel sets), numpy excepted."""

PLATFORM_TAGS = {
    "linux-x64": ["manylinux_2_28_x86_64", "manylinux_2_17_x86_64", "manylinux2014_x86_64"],
    "windows-x64": ["win_amd64"],
    "macos-arm64": ["macosx_12_0_arm64", "macosx_11_0_arm64"],
    "macos-x64": ["macosx_11_0_x86_64", "macosx_10_13_x86_64", "macosx_12_0_x86_64"],
}
"""pip platform tags per Blender platform, preferred first (Blender 4.2+: glibc
2.28, macOS 11.2+; opencv 4.10 ships Intel-mac wheels for macOS 12+ only)."""

EXCLUDE = shutil.ignore_patterns("__pycache__", "*.pyc", ".pytest_cache", "*.part", "*.part.exr")


def _norm(name: str) -> str:
    return re.sub(r"[-_.]+", "_", name).lower()


def read_pins(path: Path = ROOT / "requirements" / "core.txt") -> dict[str, str]:
    """``{normalised name: version}`` of the ``name==version`` lines."""
    pins = {}
    for line in path.read_text(encoding="utf-8").splitlines():
        line = line.split("#", 1)[0].strip()
        m = re.match(r"^([A-Za-z0-9_.\-]+)==([^\s;]+)", line)
        if m:
            pins[_norm(m.group(1))] = m.group(2)
    return pins


def blender_ext_cli() -> Path:
    """``blender_ext.py`` shipped inside the installed bpy module."""
    import importlib.util

    spec = importlib.util.find_spec("bpy")
    if spec is None or not spec.submodule_search_locations:
        raise SystemExit("error: the bpy module is not installed in this interpreter; run ./dev.sh setup")
    base = Path(list(spec.submodule_search_locations)[0])
    hits = sorted(base.glob("*/scripts/addons_core/bl_pkg/cli/blender_ext.py"))
    if not hits:
        raise SystemExit(f"error: blender_ext.py not found under {base}")
    return hits[-1]


def _cached(cache: Path, name: str, version: str) -> list[Path]:
    want = f"{_norm(name)}-{version}-"
    return [Path(p) for p in glob.glob(str(cache / "*.whl")) if _norm(Path(p).name.split("-")[0]) + "-" +
            Path(p).name.split("-")[1] + "-" == want]


def fetch_wheels(platform: str, cache_root: Path, pins: dict[str, str], offline: bool = False) -> list[Path]:
    """The platform's wheels, downloading those not in the cache."""
    cache = cache_root / platform
    cache.mkdir(parents=True, exist_ok=True)
    wheels = []
    for pkg in RUNTIME_PACKAGES:
        version = pins.get(_norm(pkg))
        if version is None:
            raise SystemExit(f"error: {pkg} has no pin in requirements/core.txt")
        hit = _cached(cache, pkg, version)
        if not hit:
            if offline:
                raise SystemExit(f"error: {pkg}=={version} for {platform} is not in {cache} (drop --offline)")
            cmd = [sys.executable, "-m", "pip", "download", "--disable-pip-version-check", "-q", "--no-deps",
                   "--only-binary=:all:", "--python-version=3.11", "--implementation=cp", "--dest", str(cache)]
            for tag in PLATFORM_TAGS[platform]:
                cmd.append(f"--platform={tag}")
            cmd.append(f"{pkg}=={version}")
            print(f"  downloading {pkg}=={version} for {platform}", flush=True)
            if subprocess.run(cmd).returncode != 0:
                raise SystemExit(f"error: pip could not download {pkg}=={version} for {platform} "
                                 f"(tags {', '.join(PLATFORM_TAGS[platform])}); see pip's message above")
            hit = _cached(cache, pkg, version)
            if not hit:
                raise SystemExit(f"error: pip did not leave a {pkg}=={version} wheel in {cache}")
        wheels.append(sorted(hit)[-1])
    return wheels


def _toml_list(items) -> str:
    return "[" + ", ".join(f'"{i}"' for i in items) + "]"


def stage(stage_dir: Path, platforms: list[str], wheels: dict[str, list[Path]]) -> Path:
    """Lay out the package; returns its folder."""
    if stage_dir.exists():
        shutil.rmtree(stage_dir)
    pkg = stage_dir / "kasumi"
    (pkg / "wheels").mkdir(parents=True)
    shutil.copy2(ROOT / "addon" / "extension_init.py", pkg / "__init__.py")
    shutil.copytree(ROOT / "addon", pkg / "addon", ignore=EXCLUDE)
    shutil.copytree(ROOT / "core", pkg / "core", ignore=EXCLUDE)
    names = []
    for plat in platforms:
        for w in wheels[plat]:
            if w.name not in names:
                shutil.copy2(w, pkg / "wheels" / w.name)
                names.append(w.name)
    manifest = (ROOT / "blender_manifest.toml").read_text(encoding="utf-8")
    extra = (f"platforms = {_toml_list(platforms)}\n"
             f"wheels = {_toml_list('./wheels/' + n for n in sorted(names))}\n")
    # top-level keys must come before the first [table]
    i = manifest.index("\n[")
    manifest = manifest[: i + 1] + extra + manifest[i + 1:]
    (pkg / "blender_manifest.toml").write_text(manifest, encoding="utf-8")
    return pkg


def build(platforms: list[str], output_dir: Path, cache_dir: Path, offline: bool = False) -> list[Path]:
    pins = read_pins()
    wheels = {p: fetch_wheels(p, cache_dir, pins, offline) for p in platforms}
    pkg = stage(ROOT / "build" / "extension", platforms, wheels)
    cli = blender_ext_cli()
    output_dir.mkdir(parents=True, exist_ok=True)
    before = set(output_dir.glob("*.zip"))
    cmd = [sys.executable, str(cli), "build", "--source-dir", str(pkg), "--output-dir", str(output_dir)]
    cmd.append("--split-platforms")
    if subprocess.run(cmd).returncode != 0:
        raise SystemExit("error: blender_ext.py build failed (see above)")
    version = re.search(r'^version\s*=\s*"([^"]+)"', (pkg / "blender_manifest.toml").read_text(), re.M).group(1)
    zips = [output_dir / f"kasumi-{version}-{p.replace('-', '_')}.zip" for p in platforms]
    missing = [z for z in zips if not z.is_file()]
    if missing:
        made = sorted(set(output_dir.glob("*.zip")) - before)
        raise SystemExit(f"error: expected {', '.join(map(str, missing))}; the build wrote {made}")
    for z in zips:
        if subprocess.run([sys.executable, str(cli), "validate", str(z)]).returncode != 0:
            raise SystemExit(f"error: {z} did not validate (see above)")
        print(f"built {z} ({z.stat().st_size / 1e6:.1f} MB)", flush=True)
    return zips


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--platform", action="append", choices=sorted(PLATFORM_TAGS),
                   help="build only this platform (repeatable; default: all)")
    p.add_argument("--output-dir", type=Path, default=ROOT / "dist")
    p.add_argument("--cache-dir", type=Path, default=ROOT / "build" / "wheels-cache")
    p.add_argument("--offline", action="store_true", help="use only wheels already in the cache")
    a = p.parse_args(argv)
    platforms = a.platform or list(PLATFORM_TAGS)
    build(platforms, a.output_dir.resolve(), a.cache_dir.resolve(), a.offline)
    return 0


if __name__ == "__main__":
    sys.exit(main())
