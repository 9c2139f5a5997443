"""
Blender halves of tests/blender/test_sequence.py (imported by bpy_checks.py)
===========================================================================

*Estimate Sky Sequence*: the keys it puts on the sidebar's T (or on the group's
Turbidity socket when the artist animates that), their types and
interpolation, the timeline markers of the bridged photos, a second run
replacing the first, and a refusal that changes nothing. Each ``check_*``
prints one ``RESULT`` line.
"""

from __future__ import annotations

import os
import time
from importlib import import_module

import bpy
from check_io import load_kasumi
from check_io import result as _result
from modal_fakes import Context, Event
from small_scene import build_test_scene

__all__ = ["check_sequence_cancel", "check_sequence_operator", "check_sequence_socket"]


_load = load_kasumi


def _settings(st, args):
    st.cache_dir = os.path.join(args["cache"], "")
    st.sequence_path = args["pattern"]
    st.sun_mode = "GEO"
    st.latitude, st.longitude, st.utc_offset_h = args["lat"], args["lon"], args["utc_offset_h"]


def _keys(fc):
    return [
        {"frame": kp.co.x, "value": kp.co.y, "type": kp.type, "interpolation": kp.interpolation}
        for kp in fc.keyframe_points
    ]


def _fcurve(mod, owner, prop):
    path = owner.path_from_id(prop)
    return next(fc for fc in mod.addon.compat.fcurves_of(owner.id_data) if fc.data_path == path)


def check_sequence_operator(args):
    """Keys on scene.kasumi.turbidity, markers, the plot; a second run replaces; a refused sequence changes nothing."""
    _name, mod = _load()
    sc = bpy.context.scene
    st = sc.kasumi
    _settings(st, args)
    st.turbidity = 12.0
    st.keyframe_insert("turbidity", frame=5)  # an old key inside the sequence's frames: replaced
    st.keyframe_insert("turbidity", frame=40)  # one outside: kept
    sc.timeline_markers.new("My marker", frame=2)
    ret = sorted(bpy.ops.kasumi.estimate_sequence())
    fc = _fcurve(mod, st, "turbidity")
    keys = _keys(fc)
    evaluated = []
    for f in range(1, 11):
        sc.frame_set(f)
        evaluated.append(st.turbidity)
    markers = sorted([m.frame, m.name] for m in sc.timeline_markers)
    status, diag = st.status, bpy.path.abspath(st.diagnostics_path)
    ret2 = sorted(bpy.ops.kasumi.estimate_sequence())  # again: the same keys, no second set of markers
    keys2, markers2 = _keys(fc), sorted([m.frame, m.name] for m in sc.timeline_markers)
    st.sequence_path = args["grey"]  # every photo refused: an error report, nothing changed
    failed = None
    try:
        bpy.ops.kasumi.estimate_sequence()
    except RuntimeError as exc:
        failed = str(exc)
    keys3 = _keys(fc)
    st.sequence_path = args["one_photo"]  # one picked photo of a numbered sequence: its pattern
    ret4 = sorted(bpy.ops.kasumi.estimate_sequence())
    _result(
        ret=ret,
        keys=keys,
        evaluated=evaluated,
        markers=markers,
        status=status,
        diagnostics=diag,
        ret2=ret2,
        keys2=keys2,
        markers2=markers2,
        failed=failed,
        keys3=keys3,
        ret4=ret4,
        owner=st.path_from_id("turbidity"),
        version=list(bpy.app.version),
    )


def check_sequence_socket(args):
    """With the artist animating the group's Turbidity socket, the sequence keys that socket (one home for T)."""
    _name, mod = _load()
    sc = build_test_scene()
    st = sc.kasumi
    _settings(st, args)
    st.airlight_from, st.airlight_color = "color", (0.55, 0.62, 0.8)
    mod.addon.compositor.wiring.setup(sc)
    gn = mod.addon.compositor.wiring.group_node(sc)
    sock = gn.inputs["Turbidity"]
    sock.default_value = 9.0
    sock.keyframe_insert("default_value", frame=50)  # the artist's own key: T now lives on the socket
    ret = sorted(bpy.ops.kasumi.estimate_sequence())
    owner, prop = mod.addon.compositor.wiring.turbidity_owner(sc)
    fc = _fcurve(mod, owner, prop)
    scene_keys = [fc2.data_path for fc2 in mod.addon.compat.fcurves_of(sc) if fc2.data_path == "kasumi.turbidity"]
    _result(ret=ret, owner=owner.path_from_id(prop), keys=_keys(fc), scene_keys=scene_keys)


def check_sequence_cancel(args):
    """The sequence's job (the operator's modal run) cancelled once a photo is done: it stops between photos,
    the modal half reports the cancel and nothing is keyed; the execute path's progress bar, recorded."""
    name, _mod = _load()
    seq = import_module(name + ".addon.sky.sequence")
    jobs = import_module(name + ".addon.sky.jobs")
    sc = bpy.context.scene
    st = sc.kasumi
    _settings(st, args)
    fake = type(
        "Op", (), {k: getattr(seq.KASUMI_OT_estimate_sequence, k) for k in ("modal", "end_job", "cancelled_report")}
    )()
    fake.job_finished = lambda context, result: {"FINISHED"}
    fake._job, fake._timer, reports = seq.sequence_job(seq.sequence_inputs(sc)).start(), object(), []
    fake.report = lambda kind, text: reports.append([sorted(kind), text])
    deadline = time.monotonic() + 120  # a hang guard, not a speed check
    while fake._job.fraction <= 0.0 and not fake._job.done() and time.monotonic() < deadline:
        time.sleep(0.005)
    fraction = fake._job.fraction
    ctx = Context(sc)
    rets = [sorted(fake.modal(ctx, Event("ESC")))]
    fake._job.thread.join(120)
    rets.append(sorted(fake.modal(ctx, Event("TIMER"))))
    keyed = [fc.data_path for fc in import_module(name + ".addon.compat").fcurves_of(sc)]
    with jobs.record_progress() as calls:
        ret = sorted(bpy.ops.kasumi.estimate_sequence())
    _result(
        fraction=fraction,
        rets=rets,
        reports=reports,
        result=fake._job.result,
        error=None if fake._job.error is None else str(fake._job.error),
        keyed=keyed,
        wm_calls=ctx.window_manager.calls,
        op=ret,
        stages=[c[0] for c in calls],
        fractions=[c[1] for c in calls if c[0] == "update"],
    )
