"""
Sky sequences in Blender: T estimated per photo, smoothed and keyed per frame
=============================================================================

- :class:`KASUMI_OT_estimate_sequence` (*Estimate Sky Sequence*): every photo
  of ``scene.kasumi.sequence_path`` (a folder or a ``sky_####.jpg`` pattern;
  one picked photo of a numbered sequence stands for its pattern) estimated by
  the core (:func:`core.sequence.estimate_sequence`: the sun from the Sun
  panel's place and each photo's own time in *From Place and Time* mode, else
  from each image), smoothed with each photo's sigma, and keyed where the
  sidebar's T lives (:func:`addon.compositor.wiring.turbidity_owner`: ``scene.kasumi.
  turbidity``, which drives the node group, or the group's socket when the
  artist animates that). Interactive runs estimate in a worker thread with
  progress in the status bar; Esc cancels and changes nothing.
- What an artist sees: one key per photo's frame (LINEAR interpolation);
  photos the estimator refused and outliers are keyed on the smoothed curve
  as *Breakdown* keys (bridged) and get a timeline marker ``Kasumi refused:
  ...`` / ``Kasumi outlier: ...``; the status line counts them; the plot of
  T and sigma over the frames is written to the cache folder and opens with
  Show Diagnostics.
- :func:`sequence_inputs`, :func:`run`, :func:`apply_sequence`,
  :func:`estimate_and_key`: the steps, for the operator; :func:`check_frames`,
  :func:`batch_fields`, :func:`estimate_for_batch`: ``addon/batch.py --sky
  PATTERN`` (render frames outside the sequence refused before any photo is
  estimated; each JSON line gains the frame's sigma and photo).
  :func:`draw`: the sequence's fields in the Sky sub-panel.

Imports point down: :mod:`addon.compat`, :mod:`addon.compositor.wiring`,
:mod:`.jobs`, :mod:`.sky_sources` and the core; only ``__init__``,
``ui.panels`` and the batch script import this module.
"""

from __future__ import annotations

import os

import bpy

from .. import compat
from ..compositor import wiring
from .jobs import Cancelled, Job, ModalJobOperator, run_in_foreground
from .jobs import one_line as _one_line

__all__ = [
    "BRIDGED_KEY_TYPE",
    "CLASSES",
    "MARKER_PREFIX",
    "KASUMI_OT_estimate_sequence",
    "apply_sequence",
    "batch_fields",
    "check_frames",
    "draw",
    "estimate_and_key",
    "estimate_for_batch",
    "run",
    "sequence_inputs",
    "sequence_job",
]

MARKER_PREFIX = "Kasumi "
"""Timeline markers of refused and outlier photos start with this (``Kasumi refused: ...``); a new
sequence removes the old ones."""

BRIDGED_KEY_TYPE = "BREAKDOWN"
"""Keyframe type of a bridged key (refused or outlier photo): Blender's in-between key, drawn small and
blue in the Dope Sheet and Graph Editor; the photos' own estimates are plain keyframes."""

DIAGNOSTICS_NAME = "sequence_diagnostics.png"
"""The sequence's plot in the scene's cache folder."""


def sequence_source(settings) -> str:
    """The sequence to read: a folder or a ``#`` pattern; one picked photo of a numbered sequence -> its pattern."""
    from ...core.errors import KasumiInputError
    from ...core.sequence.frames import is_sequence, pattern_of

    raw = (settings.sequence_path or "").strip()
    if not raw:
        raise KasumiInputError("no sky sequence: choose a folder or a sky_####.jpg pattern in the Kasumi panel (Sky)")
    src = compat.abspath(raw)
    if not is_sequence(src) and os.path.isfile(src):
        src = pattern_of(src)
    if not is_sequence(src):
        raise KasumiInputError(f"{src}: not a folder, a sky_####.jpg pattern or a numbered photo of a sequence")
    return src


def sequence_inputs(
    scene, source: str | None = None, overrides: dict | None = None, seq_overrides: dict | None = None
) -> dict:
    """Everything the core needs, read from the scene in the main thread (the worker touches no Blender data).

    ``overrides``: ``EstimateOptions`` fields replacing the sidebar's; ``seq_overrides``: ``SequenceOptions``
    fields (the batch script passes the options as typed).
    """
    from ...core.estimation import EstimateOptions
    from ...core.sequence import SequenceOptions
    from .jobs import refuse_linked
    from .sky_sources import estimate_options_kwargs

    refuse_linked(scene, "the keyed turbidity")
    st = scene.kasumi
    src = source or sequence_source(st)
    kwargs = estimate_options_kwargs(st, None)
    kwargs.update(overrides or {})
    kwargs["time"] = None  # each photo's own time
    geo = kwargs.get("latitude") is not None
    seq = {
        "map_by": st.sequence_map_by,
        "start_frame": int(st.sequence_start_frame),
        "fps": float(scene.render.fps) / float(scene.render.fps_base or 1.0),
        "utc_offset_h": float(st.utc_offset_h) if geo else None,
        "smoothing": float(st.sequence_smoothing),
        "outlier_sigma": float(st.sequence_outlier_sigma),
    }
    seq.update(seq_overrides or {})
    diag = os.path.join(compat.cache_paths(scene)["dir"], DIAGNOSTICS_NAME) if st.write_diagnostics else None
    return {
        "source": src,
        "options": EstimateOptions(**kwargs),
        "sequence": SequenceOptions(**seq),
        "diagnostics": diag,
    }


def run(inputs: dict, progress=None, cancel=None):
    """The core's :func:`core.sequence.estimate_sequence` on :func:`sequence_inputs` (no Blender data: thread-safe)."""
    from ...core.sequence import estimate_sequence

    return estimate_sequence(
        inputs["source"],
        inputs["options"],
        inputs["sequence"],
        diagnostics=inputs["diagnostics"],
        progress=progress,
        cancel=cancel,
    )


def _fcurve(owner, prop):
    path = owner.path_from_id(prop)
    return next((fc for fc in compat.fcurves_of(owner.id_data) if fc.data_path == path), None)


def _marker_name(frame) -> str:
    reason = frame.reason.split(";")[0].split(" (")[0]
    return f"{MARKER_PREFIX}{frame.status}: {reason}"[:63]  # Blender's names hold 63 bytes


def _clear_old(scene, owner, prop, first: int, last: int) -> int:
    """Remove this property's keys within [first, last] and every Kasumi marker; returns the keys removed."""
    for m in [m for m in scene.timeline_markers if m.name.startswith(MARKER_PREFIX)]:
        scene.timeline_markers.remove(m)
    fc = _fcurve(owner, prop)
    if fc is None:
        return 0
    old = [kp for kp in fc.keyframe_points if first - 0.5 <= kp.co.x <= last + 0.5]
    for kp in reversed(old):
        fc.keyframe_points.remove(kp)
    return len(old)


def apply_sequence(scene, result) -> dict:
    """Key the smoothed T of every keyed photo where the sidebar's T lives; mark the bridged ones.

    Returns ``{"keys", "bridged", "replaced", "clamped", "owner"}``. Keys are LINEAR; a bridged key
    (refused or outlier photo) is a :data:`BRIDGED_KEY_TYPE` key with a timeline marker. A curve value
    outside the property's [1, 20] is keyed at the limit and listed in ``clamped``.
    """
    owner, prop = wiring.turbidity_owner(scene)
    keys = result.keyed()
    replaced = _clear_old(scene, owner, prop, keys[0].frame, keys[-1].frame)
    rna = owner.bl_rna.properties[prop]
    lo, hi = float(rna.hard_min), float(rna.hard_max)
    clamped = []
    first = keys[0]
    setattr(owner, prop, min(max(first.smoothed, lo), hi))
    owner.keyframe_insert(prop, frame=first.frame)  # creates the action and F-curve as Blender does
    fc = _fcurve(owner, prop)
    for f in keys:
        value = min(max(f.smoothed, lo), hi)
        if value != f.smoothed:
            clamped.append(f.frame)
        fc.keyframe_points.insert(f.frame, value, options={"FAST"})  # a key on the same frame is replaced
        if f.bridged:
            scene.timeline_markers.new(_marker_name(f), frame=f.frame)
    bridged = {f.frame: f.bridged for f in keys}
    for kp in fc.keyframe_points:
        frame = int(round(kp.co.x))
        if frame in bridged and abs(kp.co.x - frame) < 1e-6:
            kp.type = BRIDGED_KEY_TYPE if bridged[frame] else "KEYFRAME"
            kp.interpolation = "LINEAR"
    fc.update()
    setattr(owner, prop, float(fc.evaluate(scene.frame_current)))  # the sidebar shows this frame's key now
    return {
        "keys": len(keys),
        "bridged": [f.frame for f in keys if f.bridged],
        "replaced": replaced,
        "clamped": clamped,
        "owner": owner.path_from_id(prop),
    }


def _status_text(result, applied) -> str:
    keys = result.keyed()
    c = result.counts()
    values = [f.smoothed for f in keys]
    text = (
        f"Sequence: {applied['keys']} keys, frames {keys[0].frame}-{keys[-1].frame}, T {min(values):.2f}-"
        f"{max(values):.2f}; {c['refused']} refused and {c['outlier']} outlier bridged (markers)"
    )
    if c["skipped"]:
        text += f"; {c['skipped']} photo(s) not keyed"
    return text


def _store(scene, result, applied) -> None:
    st = scene.kasumi
    st.status = _status_text(result, applied)
    if result.diagnostics and os.path.isfile(result.diagnostics):
        st.diagnostics_path = result.diagnostics


def estimate_and_key(scene, source=None, overrides=None, seq_overrides=None, progress=None):
    """Estimate the scene's sky sequence and key it (synchronously): ``(result, applied)``."""
    result = run(sequence_inputs(scene, source, overrides, seq_overrides), progress)
    applied = apply_sequence(scene, result)
    _store(scene, result, applied)
    return result, applied


def _spans(frames) -> str:
    """``1-3, 7`` of sorted frame numbers."""
    out: list[str] = []
    run: list[int] = []
    for f in sorted(frames):
        if run and f != run[-1] + 1:
            out.append(f"{run[0]}-{run[-1]}" if len(run) > 1 else f"{run[0]}")
            run = []
        run.append(f)
    out.append(f"{run[0]}-{run[-1]}" if len(run) > 1 else f"{run[0]}")
    return ", ".join(out)


def check_frames(inputs: dict, frames) -> None:
    """Refuse render frames outside the sequence's keyed frames, before any photo is estimated (batch)."""
    from ...core.errors import KasumiInputError
    from ...core.sequence import plan_sequence

    plan = plan_sequence(inputs["source"], inputs["options"], inputs["sequence"])
    keyed = sorted(s.frame for s in plan.slots if s.frame is not None)
    outside = [f for f in frames if not keyed[0] <= f <= keyed[-1]]
    if outside:
        raise KasumiInputError(
            f"--frames: frame(s) {_spans(outside)} lie outside the sky sequence's frames "
            f"{keyed[0]}-{keyed[-1]}; change --frames or --start-frame"
        )


def batch_fields(result, frame: int) -> dict:
    """What a batch JSON line adds for a frame of a sequence: its smoothed sigma and the photo behind its key."""
    _T, sigma, rec = result.at(frame)
    return {
        "turbidity_sigma": sigma,
        "sky_status": rec.status if rec else "between",
        "sky_file": os.path.basename(rec.path) if rec else None,
        "turbidity_raw": rec.turbidity if rec else None,
        "turbidity_raw_sigma": rec.sigma if rec else None,
        "bridged": rec.bridged if rec else False,
        "sky_reason": (rec.reason or None) if rec else None,
        "estimate_seconds": result.seconds,
    }


def estimate_for_batch(scene, source: str, overrides: dict, seq_overrides: dict, frames, cancel=None):
    """``addon/batch.py --sky PATTERN``: check the frames, estimate, key; returns ``frame -> JSON fields``.

    ``cancel()`` is called before each photo (the batch script's Ctrl-C check, which raises to stop)."""
    inputs = sequence_inputs(scene, source, overrides, seq_overrides)
    check_frames(inputs, frames)
    result = run(inputs, cancel=cancel)
    applied = apply_sequence(scene, result)
    _store(scene, result, applied)
    return lambda frame: batch_fields(result, frame)


def _report_result(op, scene, result, applied) -> None:
    op.report({"INFO"}, scene.kasumi.status)
    for w in result.warnings[:8]:
        op.report({"WARNING"}, w)
    if applied["clamped"]:
        op.report({"WARNING"}, f"frames {applied['clamped']}: the curve left T's range [1, 20]; keyed at the limit")


class KASUMI_OT_estimate_sequence(ModalJobOperator, bpy.types.Operator):
    """Estimate T for every photo of the sky sequence (a folder or a sky_####.jpg pattern), smooth it with each
    photo's uncertainty and key the Turbidity per frame; photos the estimator refuses and outliers are bridged by
    the curve and marked in the timeline (Esc cancels)"""

    bl_idname = "kasumi.estimate_sequence"
    bl_label = "Estimate Sky Sequence"
    bl_description = (
        "Estimate T for every photo of the sky sequence, smooth it by each photo's uncertainty and key"
        " Turbidity per frame (Esc cancels)"
    )
    bl_options = {"REGISTER", "UNDO"}

    job_title = "estimating the sky sequence"
    cancelled_report = "sequence estimate cancelled; nothing changed"

    @classmethod
    def poll(cls, context):
        return context.scene is not None and hasattr(context.scene, "kasumi")

    def execute(self, context):
        ok, out = run_in_foreground(
            self,
            context,
            lambda progress: estimate_and_key(context.scene, progress=progress),
            "sequence estimate failed",
        )
        if not ok:
            return out
        _report_result(self, context.scene, *out)
        return {"FINISHED"}

    def invoke(self, context, event):
        if bpy.app.background or context.window is None:
            return self.execute(context)
        from ...core.errors import KasumiError

        try:
            inputs = sequence_inputs(context.scene)
        except KasumiError as exc:
            self.report({"ERROR"}, _one_line(exc))
            return {"CANCELLED"}

        return self.start_job(context, sequence_job(inputs))

    def job_finished(self, context, result):
        applied = apply_sequence(context.scene, result)
        _store(context.scene, result, applied)
        _report_result(self, context.scene, result, applied)
        return {"FINISHED"}


def sequence_job(inputs) -> Job:
    """The sequence's estimate (``inputs``: :func:`sequence_inputs`) as a :class:`addon.sky.jobs.Job`; a cancel
    stops it between photos and nothing is keyed (the operator applies the result only when it ends)."""

    def work(progress, cancelled):
        from ...core.sequence import SequenceCancelled

        try:
            return run(inputs, progress, cancel=cancelled)
        except SequenceCancelled:
            raise Cancelled from None

    return Job(work, failure="sequence estimate failed")


def draw(layout, context) -> None:
    """The sky sequence's fields and button (in the Sky sub-panel, under the photo's geometry)."""
    st = context.scene.kasumi
    box = layout.box()
    col = box.column()
    col.label(text="Sky Sequence (time-lapse)", icon="SEQUENCE")
    col.prop(st, "sequence_path")
    col.prop(st, "sequence_map_by")
    col.prop(st, "sequence_start_frame")
    if st.sequence_map_by == "time":
        r = context.scene.render
        col.label(text=f"{r.fps / (r.fps_base or 1.0):g} fps (the scene's); the first photo's time at the start")
    sub = col.column(align=True)
    sub.prop(st, "sequence_smoothing")
    sub.prop(st, "sequence_outlier_sigma")
    col.operator("kasumi.estimate_sequence", icon="RENDER_ANIMATION")


CLASSES = (KASUMI_OT_estimate_sequence,)
