"""
``kasumi farm``: Kasumi shots and sky archives on a render farm (Open Job Description)
=====================================================================================

``kasumi farm bundle OUT_DIR --blend B --sky 'sky/sky_####.jpg' --background BG
--output out/shot_####.png --frames 1-240 --blender EXE [options]`` writes a
job bundle (``template.yaml``, ``parameter_values.yaml``,
``asset_references.yaml``, ``openjd_params.yaml``; :mod:`core.farm.bundle`)
that ``openjd run`` runs locally and ``deadline bundle submit`` submits. The
options are the batch script's (checked as it checks them, exit 2 before
anything is written; :mod:`core.farm.spec`). ``--blender`` is probed for its
Blender version (a Blender binary: ``EXE --version``; a Python with bpy), which
picks the extension zip's line: ``--extension-zip``, else
``dist/kasumi-<version>-<line>-<platform>.zip`` of this checkout, else built
with ``tools/build_extension.py`` (a checkout only).

``kasumi farm check BUNDLE`` validates the bundle's template and values with
openjd-model (the ``kasumi[farm]`` extra, imported only here): the job is
created from them as a farm would.

- :func:`add_parser`, :func:`run_bundle`, :func:`run_check`, :func:`probe_blender`.
"""

from __future__ import annotations

import argparse
import functools
import os
import platform
import re
import subprocess
import sys
from typing import Any

from ..errors import KasumiInputError, one_line
from .main import SUBCOMMANDS

__all__ = ["add_parser", "find_extension_zip", "probe_blender", "run_bundle", "run_check"]

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
"""The checkout (or site-packages) folder that holds ``core/``."""


def add_parser(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    from ..farm.spec import add_farm_arguments

    p = subparsers.add_parser(
        "farm",
        help=SUBCOMMANDS["farm"][1],
        description="Kasumi on a render farm: a job bundle of Estimate sky -> Smooth -> Render (docs/farm.md).",
    )
    sub = p.add_subparsers(dest="farm_command", metavar="FARM_COMMAND", parser_class=type(p))
    sub.required = True
    b = sub.add_parser("bundle", help="write a job bundle for a shot", description=run_bundle.__doc__)
    b.add_argument("out_dir", metavar="OUT_DIR", help="the bundle's folder (created)")
    b.add_argument("--json", action="store_true", help="print one JSON object")
    add_farm_arguments(b)
    b.set_defaults(func=run_bundle, summary=_summary)
    c = sub.add_parser("check", help="validate a bundle with openjd-model (pip install 'kasumi[farm]')")
    c.add_argument("bundle", metavar="BUNDLE", help="the bundle's folder")
    c.add_argument("--json", action="store_true", help="print one JSON object")
    c.set_defaults(func=run_check, summary=lambda r: f"{r['bundle']}: valid ({', '.join(r['steps'])})")


def _platform() -> str:
    machine = platform.machine().lower()
    arch = "arm64" if machine in ("arm64", "aarch64") else "x64"
    system = {"darwin": "macos", "win32": "windows"}.get(sys.platform, "linux")
    return f"{system}-{arch}"


@functools.cache
def probe_blender(exe: str) -> tuple[str, tuple[int, int]]:
    """``(kind, (major, minor))`` of ``--blender``: a Blender binary (``blender``) or a Python with bpy (``python``)."""
    is_binary = os.path.basename(exe).lower().startswith("blender")
    cmd = [exe, "--version"] if is_binary else [exe, "-c", "import bpy; print('Blender', bpy.app.version_string)"]
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=180)
    except (OSError, subprocess.TimeoutExpired) as exc:
        raise KasumiInputError(f"--blender {exe}: cannot run it ({exc})") from None
    words = [ln.split() for ln in proc.stdout.splitlines() if ln.startswith("Blender ")]
    if proc.returncode != 0 or not words:
        what = "a Blender binary" if is_binary else "a Python with the bpy module"
        raise KasumiInputError(
            f"--blender {exe}: not {what} (exit {proc.returncode}); give Blender or a Python with bpy"
        )
    major, minor = (int(x) for x in words[0][1].split(".")[:2])
    return ("blender" if is_binary else "python"), (major, minor)


def _blender(args: argparse.Namespace) -> tuple[str, tuple[int, int]]:
    """``(kind, version)``: from ``--blender-version`` and the name when given, else probed."""
    if not args.blender_version:
        return probe_blender(args.blender)
    m = re.fullmatch(r"\s*(\d+)\.(\d+)(?:\.\d+)?\s*", args.blender_version)
    if not m:
        raise KasumiInputError(f"--blender-version {args.blender_version!r}: use MAJOR.MINOR such as 4.5")
    kind = "blender" if os.path.basename(args.blender).lower().startswith("blender") else "python"
    return kind, (int(m.group(1)), int(m.group(2)))


def find_extension_zip(version: tuple[int, int]) -> str:
    """This checkout's zip for the Blender line of ``version`` (``dist/``), built when it is missing."""
    from .. import __version__

    line = "blender5" if tuple(version) >= (5, 1) else "blender4"
    plat = _platform()
    path = os.path.join(ROOT, "dist", f"kasumi-{__version__}-{line}-{plat}.zip")  # tools/build_extension.zip_name
    if os.path.isfile(path):
        return path
    tool = os.path.join(ROOT, "tools", "build_extension.py")
    if not os.path.isfile(tool):
        raise KasumiInputError(f"no extension zip for Blender {version[0]}.{version[1]}: give --extension-zip ZIP")
    sys.stderr.write(f"kasumi farm: building the {line} extension zip for {plat} ({tool})\n")
    proc = subprocess.run(
        [sys.executable, tool, "--platform", plat, "--line", line, "--output-dir", os.path.dirname(path)],
        capture_output=True,
        text=True,
    )
    if proc.returncode != 0 or not os.path.isfile(path):
        why = (proc.stderr.strip().splitlines() or ["no message"])[-1]  # the tool's last line says why
        raise KasumiInputError(f"building the extension zip failed: {why}; give --extension-zip ZIP")
    return path


def run_bundle(args: argparse.Namespace) -> dict[str, Any]:
    """Write a job bundle (template.yaml, parameter_values.yaml, asset_references.yaml, openjd_params.yaml)."""
    import dataclasses

    from ..farm.bundle import job_template, write_bundle
    from ..farm.spec import make_spec

    spec = make_spec(args, kind="python", extension_zip=args.extension_zip)  # every option, before anything runs
    kind, version = _blender(args)
    zip_path = os.path.abspath(args.extension_zip or find_extension_zip(version))
    spec = dataclasses.replace(spec, kind=kind, extension_zip=zip_path)
    files = write_bundle(args.out_dir, spec)
    return {
        "bundle": os.path.abspath(args.out_dir),
        "files": files,
        "steps": [s["name"] for s in job_template(spec)["steps"]],
        "blender": {"executable": args.blender, "kind": kind, "version": list(version)},
        "extension_zip": spec.extension_zip,
        "frames": spec.frames,
        "photos": spec.photos,
    }


def _summary(r: dict[str, Any]) -> str:
    return (
        f"{r['bundle']}: steps {' -> '.join(r['steps'])}; frames {r['frames']}"
        + (f", {r['photos']} sky photos" if r["photos"] else "")
        + f"\nrun it: openjd run {r['bundle']}/template.yaml --step Render --run-dependencies "
        f"--job-param file://{r['bundle']}/openjd_params.yaml"
    )


def run_check(args: argparse.Namespace) -> dict[str, Any]:
    """Validate BUNDLE's template and parameter values with openjd-model (creates the job as a farm would)."""
    try:
        from openjd.model import DecodeValidationError, create_job, decode_job_template, preprocess_job_parameters
    except ImportError:
        raise KasumiInputError("kasumi farm check needs openjd-model: pip install 'kasumi[farm]'") from None
    from ..farm.bundle import BUNDLE_FILES

    missing = [n for n in BUNDLE_FILES if not os.path.isfile(os.path.join(args.bundle, n))]
    if missing:
        raise KasumiInputError(f"{args.bundle}: not a Kasumi job bundle ({missing[0]} is missing)")
    from pathlib import Path

    import yaml

    with open(os.path.join(args.bundle, "template.yaml"), encoding="utf-8") as f:
        doc = yaml.safe_load(f)
    with open(os.path.join(args.bundle, "openjd_params.yaml"), encoding="utf-8") as f:
        values = yaml.safe_load(f)
    try:
        template = decode_job_template(template=doc, supported_extensions=["TASK_CHUNKING"])
        params = preprocess_job_parameters(
            job_template=template,
            job_parameter_values=values,
            job_template_dir=Path(args.bundle).resolve(),
            current_working_dir=Path.cwd(),
        )
        job = create_job(job_template=template, job_parameter_values=params)
    except (DecodeValidationError, ValueError) as exc:
        raise KasumiInputError(f"{args.bundle}: invalid job bundle: {one_line(exc)}") from None
    return {"bundle": os.path.abspath(args.bundle), "valid": True, "steps": [s.name for s in job.steps]}
