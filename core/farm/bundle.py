"""
The farm job bundle: an Open Job Description template and its values
====================================================================

:func:`write_bundle` writes, into one folder, the job bundle that Deadline
Cloud's ``deadline bundle submit`` (and its Blender submitter) reads and
``openjd run`` runs locally:

- ``template.yaml``: the job template (``specificationVersion:
  jobtemplate-2023-09``, extension ``TASK_CHUNKING``) built by
  :func:`job_template`: a job environment *Kasumi* that installs the
  extension zip into a job-local Blender user folder, then the steps
  *Estimate sky* (tasks over the sequence's photos, chunked), *Smooth* (one
  task) and *Render* (the last step; tasks over the frames, chunked), each
  depending on the one before. A job without a sky sequence (one sky photo,
  ``--turbidity``, ``--sky-from world|background``) has the *Render* step
  only: the batch script estimates in each task, as it does on one machine.
- ``parameter_values.yaml``: ``parameterValues: [{name, value}, ...]``;
- ``asset_references.yaml``: ``assetReferences: {inputs: {filenames,
  directories}, outputs: {directories}, referencedPaths}`` (Deadline Cloud's
  job attachments upload the inputs and download the outputs);
- ``openjd_params.yaml``: the same values as plain ``key: value`` lines, for
  ``openjd run --job-param file://BUNDLE/openjd_params.yaml``.

Files and folders are ``PATH`` job parameters (``objectType`` FILE or
DIRECTORY, ``dataFlow`` IN or OUT), so path mapping rules apply to them. The
options of the estimate and of the compositing travel as JSON lists of
command-line words (``EstimateArgs``, ``RenderArgs``), checked before the
bundle is written.

Public: :class:`JobSpec`, :func:`job_template`, :func:`parameter_values`,
:func:`asset_references`, :func:`write_bundle`, :func:`frame_output`,
:data:`BUNDLE_FILES`.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import os
import re
from collections.abc import Iterable
from typing import Any

from ..errors import KasumiInputError
from .runner import RUNNER, RUNNER_NAME
from .yamltext import dump

__all__ = [
    "BUNDLE_FILES",
    "JobSpec",
    "asset_references",
    "frame_output",
    "job_template",
    "openjd_params",
    "parameter_values",
    "write_bundle",
]

BUNDLE_FILES = ("template.yaml", "parameter_values.yaml", "asset_references.yaml", "openjd_params.yaml")
SPECIFICATION = "jobtemplate-2023-09"

Doc = dict[str, Any]
"""A JSON/YAML object of the bundle (values of any JSON type)."""


@dataclasses.dataclass(frozen=True)
class JobSpec:
    """One farm job: every path absolute, every option checked (``kasumi farm bundle`` fills it)."""

    name: str
    blend: str
    background: str
    output_dir: str
    output_name: str
    frames: str
    blender: str
    kind: str  # "blender" (a Blender binary) or "python" (a Python with bpy)
    extension_zip: str
    render_args: tuple[str, ...] = ()
    estimate_args: tuple[str, ...] = ()
    sky_folder: str | None = None  # a sequence: its folder ...
    sky_pattern: str | None = None  # ... and its file pattern ("." for every photo of the folder)
    photos: int = 0  # the sequence's photo count
    sky_photo: str | None = None  # one sky photo (the batch estimates it in each task)
    work_dir: str | None = None  # the sequence's records and curve
    chunk: int = 1
    sky_chunk: int = 4

    @property
    def sequence(self) -> bool:
        return self.sky_folder is not None


def frame_output(template: str, frame: int, several: bool) -> str:
    """The file of ``frame``: ``#`` runs -> the zero-padded frame; several frames without ``#``: ``_NNNN``
    before the extension (``addon/batch.py``'s naming, so a farm frame has the batch's name).

    >>> frame_output("out/shot_####.png", 7, True)
    'out/shot_0007.png'
    """
    if "#" in template:
        return re.sub(r"#+", lambda m: f"{frame:0{len(m.group(0))}d}", template)
    if several:
        stem, ext = os.path.splitext(template)
        return f"{stem}_{frame:04d}{ext}"
    return template


# ------------------------------------------------------------------ template
def _path(name: str, kind: str, flow: str, description: str, control: str | None = None) -> Doc:
    d: Doc = {"name": name, "type": "PATH", "objectType": kind, "dataFlow": flow, "description": description}
    d["userInterface"] = {"control": control or ("CHOOSE_INPUT_FILE" if kind == "FILE" else "CHOOSE_DIRECTORY")}
    return d


def _string(name: str, description: str, allowed: Iterable[str] | None = None) -> Doc:
    d: Doc = {"name": name, "type": "STRING", "description": description}
    if allowed:
        d["allowedValues"] = list(allowed)
    return d


def _parameters(spec: JobSpec) -> list[Doc]:
    # BlenderFile, OutputDir and Frames as deadline-cloud-for-blender's own template names them
    out = [
        _path("BlenderFile", "FILE", "IN", "The .blend to render (self-contained: packed or relative files)."),
        _path("BackgroundPhoto", "FILE", "IN", "The photo the render is composited over."),
        _path("OutputDir", "DIRECTORY", "OUT", "Where the frames are written."),
        _string("OutputName", "The frames' file name; # -> the frame number (e.g. shot_####.png)."),
        _string("Frames", "The frames to render, e.g. 1-240."),
        _path("ExtensionZip", "FILE", "IN", "The Kasumi extension zip installed job-locally on each worker."),
        _string("BlenderExecutable", "Blender (or a Python with the bpy module) on the workers."),
        _string("BlenderKind", "blender: a Blender binary; python: a Python with bpy.", ("blender", "python")),
        _string("RenderArgs", "The compositing options as a JSON list of command-line words."),
    ]
    if spec.sequence:
        out += [
            _path("SkyFolder", "DIRECTORY", "IN", "The folder of the sky sequence's photos."),
            _string("SkyPattern", "The photos' names in SkyFolder (sky_####.jpg), or . for every photo."),
            _string("SkyPhotos", "The photos to estimate, by number in the sequence's order (1-N)."),
            _path("SkyWorkDir", "DIRECTORY", "OUT", "The sky step's records (one JSON per photo) and T curve."),
            _string("EstimateArgs", "The estimate and sequence options as a JSON list of command-line words."),
        ]
    elif spec.sky_photo:
        out.append(_path("SkyPhoto", "FILE", "IN", "The sky photo T is estimated from."))
    return out


def _command(spec: JobSpec, runner: str, words: list[str]) -> Doc:
    """A runner call under Blender's Python: ``blender -b --factory-startup --python R -- ...`` or ``PY R ...``."""
    if spec.kind == "python":
        args = [runner, *words]
    else:
        args = ["--background", "--factory-startup", "--python", runner, "--", *words]
    return {"command": "{{Param.BlenderExecutable}}", "args": args, "cancelation": {"mode": "NOTIFY_THEN_TERMINATE"}}


def _environment(spec: JobSpec) -> Doc:
    return {
        "name": "Kasumi",
        "description": "Installs the Kasumi extension zip into a Blender user folder of this session only.",
        "variables": {
            "BLENDER_USER_RESOURCES": "{{Session.WorkingDirectory}}/kasumi_blender_user",
            "PYTHONNOUSERSITE": "1",
        },
        "script": {
            "embeddedFiles": [{"name": "Runner", "type": "TEXT", "filename": RUNNER_NAME, "data": RUNNER}],
            "actions": {"onEnter": _command(spec, "{{Env.File.Runner}}", ["install", "{{Param.ExtensionZip}}"])},
        },
    }


RUNNER_PATH = "{{Session.WorkingDirectory}}/kasumi_blender_user/" + RUNNER_NAME
"""Where the environment's onEnter copies the runner (inside the job-local user folder)."""


def _chunked(name: str, rng: str, count: int) -> Doc:
    return {
        "name": name,
        "type": "CHUNK[INT]",
        "range": rng,
        "chunks": {"defaultTaskCount": int(count), "rangeConstraint": "CONTIGUOUS"},
    }


def _sky_steps(spec: JobSpec) -> list[Doc]:
    sky = ["--sky", "{{Param.SkyFolder}}/{{Param.SkyPattern}}", "--work-dir", "{{Param.SkyWorkDir}}"]
    sky += ["--args", "{{Param.EstimateArgs}}"]
    estimate: Doc = {
        "name": "Estimate sky",
        "description": "T of each photo of the sky sequence, one JSON record per photo (atomic; kept on rerun).",
        "parameterSpace": {"taskParameterDefinitions": [_chunked("Photo", "{{Param.SkyPhotos}}", spec.sky_chunk)]},
        "script": {
            "actions": {"onRun": _command(spec, RUNNER_PATH, ["estimate", "--photos", "{{Task.Param.Photo}}", *sky])}
        },
    }
    smooth: Doc = {
        "name": "Smooth",
        "description": "The sigma-aware smoothing of kasumi estimate-sequence over every photo: the T curve.",
        "dependencies": [{"dependsOn": "Estimate sky"}],
        "script": {"actions": {"onRun": _command(spec, RUNNER_PATH, ["smooth", *sky])}},
    }
    return [estimate, smooth]


def _render_step(spec: JobSpec) -> Doc:
    words = ["render", "--frames", "{{Task.Param.Frame}}", "--all-frames", "{{Param.Frames}}"]
    words += ["--blend", "{{Param.BlenderFile}}", "--background", "{{Param.BackgroundPhoto}}"]
    words += ["--output", "{{Param.OutputDir}}/{{Param.OutputName}}", "--blender", "{{Param.BlenderExecutable}}"]
    words += ["--kind", "{{Param.BlenderKind}}", "--args", "{{Param.RenderArgs}}"]
    if spec.sequence:
        words += ["--work-dir", "{{Param.SkyWorkDir}}"]
    elif spec.sky_photo:
        words += ["--sky-photo", "{{Param.SkyPhoto}}"]
    step: Doc = {
        "name": "Render",
        "description": "addon/batch.py per frame (T from the curve for a sequence), each frame written atomically.",
        "parameterSpace": {"taskParameterDefinitions": [_chunked("Frame", "{{Param.Frames}}", spec.chunk)]},
        "script": {"actions": {"onRun": _command(spec, RUNNER_PATH, words)}},
    }
    if spec.sequence:
        step["dependencies"] = [{"dependsOn": "Smooth"}]
    return step


def job_template(spec: JobSpec) -> Doc:
    """The OpenJD job template of ``spec`` (a dict; :func:`write_bundle` writes it as YAML)."""
    return {
        "specificationVersion": SPECIFICATION,
        "extensions": ["TASK_CHUNKING"],
        "name": spec.name,
        "description": "Kasumi: sky sequence -> T curve -> aerial perspective render (kasumi farm bundle).",
        "parameterDefinitions": _parameters(spec),
        "jobEnvironments": [_environment(spec)],
        "steps": [*(_sky_steps(spec) if spec.sequence else []), _render_step(spec)],
    }


# -------------------------------------------------------------------- values
def openjd_params(spec: JobSpec) -> Doc:
    """Every job parameter's value (``openjd_params.yaml``)."""
    v: Doc = {
        "BlenderFile": spec.blend,
        "BackgroundPhoto": spec.background,
        "OutputDir": spec.output_dir,
        "OutputName": spec.output_name,
        "Frames": spec.frames,
        "ExtensionZip": spec.extension_zip,
        "BlenderExecutable": spec.blender,
        "BlenderKind": spec.kind,
        "RenderArgs": json.dumps(list(spec.render_args)),
    }
    if spec.sequence:
        v.update(
            SkyFolder=spec.sky_folder,
            SkyPattern=spec.sky_pattern,
            SkyPhotos=f"1-{spec.photos}",
            SkyWorkDir=spec.work_dir,
            EstimateArgs=json.dumps(list(spec.estimate_args)),
        )
    elif spec.sky_photo:
        v["SkyPhoto"] = spec.sky_photo
    return v


def parameter_values(spec: JobSpec) -> Doc:
    """``parameter_values.yaml`` as Deadline Cloud's bundles have it."""
    return {"parameterValues": [{"name": k, "value": v} for k, v in openjd_params(spec).items()]}


def asset_references(spec: JobSpec) -> Doc:
    """``asset_references.yaml``: the files job attachments upload and the folders they download."""
    files = [spec.blend, spec.background, spec.extension_zip] + ([spec.sky_photo] if spec.sky_photo else [])
    dirs = [spec.sky_folder] if spec.sequence else []
    outs = [spec.output_dir] + ([spec.work_dir] if spec.sequence else [])
    return {
        "assetReferences": {
            "inputs": {"filenames": sorted(set(files)), "directories": sorted(set(dirs))},
            "outputs": {"directories": sorted(set(outs))},
            "referencedPaths": [],
        }
    }


def write_bundle(out_dir: str | os.PathLike[str], spec: JobSpec) -> list[str]:
    """Write the four files into ``out_dir`` (created), each atomically; returns their paths."""
    docs = {
        "template.yaml": job_template(spec),
        "parameter_values.yaml": parameter_values(spec),
        "asset_references.yaml": asset_references(spec),
        "openjd_params.yaml": openjd_params(spec),
    }
    folder = os.path.abspath(os.fspath(out_dir))
    try:
        os.makedirs(folder, exist_ok=True)
    except OSError as exc:
        raise KasumiInputError(f"{folder}: cannot create the bundle folder ({exc.strerror or exc})") from None
    written = []
    for name in BUNDLE_FILES:
        path = os.path.join(folder, name)
        _write_text(path, dump(docs[name]))
        written.append(path)
    return written


def _write_text(path: str, text: str) -> None:
    tmp = f"{path}.kasumi-tmp-{os.getpid()}"
    try:
        with open(tmp, "w", encoding="utf-8") as f:
            f.write(text)
        os.replace(tmp, path)
    except OSError as exc:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise KasumiInputError(f"cannot write {path}: {exc.strerror or exc} (disk full?)") from None
