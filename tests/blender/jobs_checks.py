"""
Blender halves of tests/blender/test_jobs.py (imported by bpy_checks.py)
=======================================================================

Long work in the sidebar -- Set Up above 2K and Match the Lighting (stepped on
the main thread) -- through the job API: a cancel after the first step changes
nothing, the modal operator reports the cancel, and the work left to run ends
as the operator does; every progress bar goes through ``jobs.progress_bar``.
Each ``check_*`` prints one ``RESULT`` line.
"""

from __future__ import annotations

from importlib import import_module

import bpy
from check_io import load_kasumi
from check_io import result as _result
from modal_fakes import Context, Event
from small_scene import build_test_scene

__all__ = ["check_long_work_jobs"]


def _snapshot(compat, sc) -> dict:
    """What Set Up or Match the Lighting would change: data-blocks, the compositor, the settings Set Up turns on."""
    nt = compat.compositor_tree(sc, create=False)
    return {
        "images": sorted(i.name for i in bpy.data.images),
        "objects": sorted(o.name for o in bpy.data.objects),
        "lights": sorted(li.name for li in bpy.data.lights),
        "worlds": sorted(w.name for w in bpy.data.worlds),
        "groups": sorted(g.name for g in bpy.data.node_groups),
        "nodes": None if nt is None else sorted(n.name for n in nt.nodes),
        "set_up": compat.SETUP_KEY in sc,
        "film_transparent": sc.render.film_transparent,
        "z_pass": sc.view_layers[0].use_pass_z,
        "world": sc.world.name if sc.world else None,
    }


def _cancelled_after_one_step(job_fn, op_cls, compat, sc) -> dict:
    """The job API (step, cancel, step) and the operator's modal half (a timer tick, then Esc) on fresh jobs."""
    before = _snapshot(compat, sc)
    job = job_fn(sc).start()
    job.step()
    first = {"fraction": job.fraction, "message": job.message, "done": job.done()}
    job.cancel()
    job.step()
    out = {"first": first, "done": job.done(), "cancelled": job.cancelled(), "result": job.result}
    out["error"] = None if job.error is None else str(job.error)
    out["unchanged"] = _snapshot(compat, sc) == before
    fake = type("Op", (), {k: getattr(op_cls, k) for k in ("modal", "end_job", "job_finished", "cancelled_report")})()
    fake._job, fake._timer, reports = job_fn(sc).start(), object(), []
    fake.report = lambda kind, text: reports.append([sorted(kind), text])
    ctx = Context(sc)
    out["modal"] = [sorted(fake.modal(ctx, Event("TIMER"))), sorted(fake.modal(ctx, Event("ESC")))]
    out["reports"], out["wm_calls"] = reports, ctx.window_manager.calls
    out["unchanged_after_esc"] = _snapshot(compat, sc) == before
    return out


def _finished(job_fn, compat, sc) -> dict:
    """A fresh job stepped to its end: how many steps, their fractions, and whether it changed the scene."""
    before = _snapshot(compat, sc)
    job = job_fn(sc).start()
    fractions = []
    for _ in range(100):  # a hang guard: a job has a handful of steps
        job.step()
        if job.done():
            break
        fractions.append(job.fraction)
    return {
        "fractions": fractions,
        "done": job.done(),
        "error": None if job.error is None else str(job.error),
        "result_keys": sorted(job.result or {}),
        "changed": _snapshot(compat, sc) != before,
    }


def _recorded(jobs, op) -> list:
    """The progress bar's calls while ``op()`` runs (its execute path, as scripts and the batch call it)."""
    with jobs.record_progress() as calls:
        ret = sorted(op())
    return [ret, [c[0] for c in calls], [round(c[1], 3) for c in calls if c[0] == "update"]]


def check_long_work_jobs(args):
    name, _mod = load_kasumi()
    compat = import_module(name + ".addon.compat")
    jobs = import_module(name + ".addon.sky.jobs")
    ops = import_module(name + ".addon.ui.operators")
    lighting = import_module(name + ".addon.sky.lighting")
    estimate = import_module(name + ".addon.sky.estimate")
    sc = build_test_scene(args["width"], args["height"], 1)
    sc.kasumi.background_path = args["background"]
    sc.kasumi.airlight_from = "background"
    sc.kasumi.turbidity = 3.0
    out = {"setup": _cancelled_after_one_step(ops.setup_job, ops.KASUMI_OT_setup_compositor, compat, sc)}
    out["setup_run"] = _finished(ops.setup_job, compat, sc)
    bpy.ops.kasumi.remove_compositor()
    out["setup_op"] = _recorded(jobs, bpy.ops.kasumi.setup_compositor)
    estimate.store_result(
        sc,
        {
            "turbidity": 3.0,
            "turbidity_sigma": 0.05,
            "inlier_fraction": 0.9,
            "sun_source": "given",
            "sun_zenith_deg": 40.0,
            "sun_azimuth_deg": 120.0,
        },
    )
    out["lighting"] = _cancelled_after_one_step(lighting.lighting_job, lighting.KASUMI_OT_match_lighting, compat, sc)
    out["lighting_run"] = _finished(lighting.lighting_job, compat, sc)
    out["lighting_op"] = _recorded(jobs, bpy.ops.kasumi.match_lighting)
    _result(**out)
