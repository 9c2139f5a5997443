"""
Kasumi batch renders: estimate T, set up the compositor, render, write
======================================================================

Runs inside Blender::

    blender --background SCENE.blend --python addon/batch.py -- \\
        --sky SKY --background PHOTO --output OUT [--turbidity T [T ...]] \\
        [--airlight-from background|sky|color] [--airlight-color R G B] [--frames A-B]

or with the pip bpy module (same options plus ``--blend``)::

    .venv/bin/python addon/batch.py --blend SCENE.blend --sky SKY --background PHOTO --output OUT

It uses the installed Kasumi extension (enabling it when needed) and, in a
repository checkout only, otherwise loads the checkout's copy as a local
extension (``tools/devload.py``, which the extension zip does not carry). For every
frame it renders the passes once (Combined + Depth), composites with the
"Kasumi Aerial Perspective" node group over the background photo and writes
``OUT`` (``#`` in the name becomes the zero-padded frame number; several
frames without ``#`` get ``_NNNN`` before the extension). Several values after
``--turbidity`` re-composite the same passes at each T without re-rendering
(``_T<T>`` is added before the extension: two decimals, more where two
values would share a name). stdout carries only one JSON line
per frame and T (``frame``, ``turbidity``, ``seconds``, ``output``, ...);
Blender's own render log goes to stderr.

This file is the script's entry only: the steps live in ``addon/pipeline/``
(:mod:`addon.pipeline.run` and the modules it names), loaded from beside this
file as a private package before Blender's scene or the extension are touched.

A sky sequence (``--sky FOLDER`` or ``--sky 'sky_####.jpg'``, a time-lapse
of an all-sky camera) is estimated photo by photo, smoothed and keyed per
frame exactly as the sidebar's *Estimate Sky Sequence* does
(:mod:`addon.sky.sequence`, the options of ``kasumi estimate-sequence``:
``--map-by``, ``--start-frame``, ``--start-time``, ``--utc-offset``,
``--smoothing``, ``--outlier-sigma``; the frame rate is the scene's). Every
rendered frame must lie within the sequence's frames (else exit 2 before any
photo is estimated), and its JSON line adds ``turbidity_sigma`` (smoothed),
``sky_status`` (ok | outlier | refused, or ``between`` two photos' frames),
``sky_file``, ``turbidity_raw``, ``turbidity_raw_sigma``, ``bridged`` and
``sky_reason``.

``--sky-from world`` estimates T from the .blend's world HDRI (its Mapping
rotation as north), ``--sky-from background`` from the sky in ``--background``
seen through the scene camera, as the sidebar's *Sky From* does.
``--match-lighting`` runs the sidebar's *Match the Lighting* once after the
estimate (a Sun lamp and a Preetham sky, or the HDRI world kept), before the
first render; every JSON line then adds ``lighting`` (its one-line summary)
and ``lighting_changes``.

Options and checks
------------------
The sky-photo and compositing options are the ``kasumi`` CLI's, built from
the one option schema (``core/options.py``, loaded from the core next to this
file before Blender's scene is touched), so they take the same spellings,
ranges and messages; nothing is clamped: ``--height 5000`` is 5000 m, a value
outside the schema's range is exit 2. Before the .blend is even opened the
options are checked as ``kasumi estimate`` checks them (``EstimateOptions``),
``--camera`` is loaded by the core (any name the CLI accepts, or a
``wavelength_nm,r,g,b`` CSV, kept in ``scene.kasumi.camera_file``) and the
inputs must exist. Exit codes as in the ``kasumi`` CLI: 0 success, 2 bad
input, 3 impossible (e.g. ``--sun-zenith 95``: the sun below the horizon),
1 an internal error, 130 interrupted; each with one line on stderr
(``KASUMI_DEBUG=1`` adds the traceback).

Files
-----
Missing output folders are created. An output that is an input (the
background, sky, .blend or camera CSV), or a symbolic or hard link to one, is
refused (exit 2) before anything renders; inputs are never written. Every
file is written under a temporary name, checked (Blender's image writers fail
silently on a full disk: the file Blender wrote is decoded, or its PNG chunks
checked, before it is renamed) and only then given its final name; a failed
write is ``cannot write OUT: ... (disk full?)``, exit 2, with nothing left
behind. The cached passes of a run live in a fresh private folder
(``.kasumi-cache-*`` inside ``--cache DIR``, or next to the output), so runs
writing into one folder never share them, and that folder is removed at the
end; with ``--cache DIR`` the last frame's ``passes.exr`` (rendered as passes
and re-composited even with a single T, so they exist) and ``camera_view.json``
are then moved into ``DIR`` (each file atomically; with several runs on one
``DIR`` the last to finish leaves its files there).

Frames are Blender's (+-1048574, the schema's ``--frames``, checked before the
.blend is opened) and taken lazily: a range of a million frames starts its
first render as soon as one would (about 3 s on the test scene) with flat
memory; outputs that already exist are matched against the inputs by their
names, never by listing every frame's.

Ctrl-C (SIGINT)
---------------
A Python signal handler cannot run while Cycles renders (C code), and an
exception raised from Cycles' Python callbacks only printed a traceback. So
the batch script installs its own SIGINT handler for the run, and a watcher
thread woken by the signal (``signal.set_wakeup_fd``; Cycles releases the
GIL while it renders): the first Ctrl-C is recorded, said at once on stderr
(``kasumi batch: Ctrl-C: stopping after the render in progress (Ctrl-C again
stops at once)``), and the run stops after the render in progress at the latest (the frame's pass render or one
composite), removes the private cache and any temporary output, prints
``kasumi batch: interrupted`` and exits 130; outputs of frames already
finished stay, complete. A second Ctrl-C exits 130 at once (``os._exit``
after removing the same temporary files), even in the middle of a render.
Under the ``blender`` binary, Blender's own background SIGINT handler (the
first Ctrl-C sets its internal break flag, which cancels the render, the
second calls ``exit()`` at once, leaving partial files) is replaced by this
one for the run, so the first Ctrl-C lets the render in progress finish
instead of cancelling it. That is what we know from Blender's source; the
tests run the pip bpy module only, so this is untested under the binary.
"""

from __future__ import annotations

import importlib
import importlib.util
import os
import sys

__all__ = [
    "build_parser",
    "main",
    "name_digits",
    "output_path",
    "parse_frames",
    "purge_session_tempdir",
    "turbidity_output_path",
]

PIPELINE_ALIAS = "_kasumi_batch"
"""Module name of ``pipeline/`` beside this file, loaded as a private package: the options are parsed and
checked (standard library and the core only) before the .blend is opened or the extension enabled."""

LOADER_ALIAS = "_kasumi_batch_loader"
"""Module name of ``pipeline/loader.py``, loaded by its path (:func:`_pipeline`)."""


def _pipeline(module: str):
    """``pipeline.<module>`` of the add-on folder this file sits in (a checkout or the installed extension)."""
    root = os.path.join(os.path.dirname(os.path.abspath(__file__)), "pipeline")
    loader = sys.modules.get(LOADER_ALIAS)
    if loader is None:  # pipeline/loader.py by its path: the one module that loads the others
        spec = importlib.util.spec_from_file_location(LOADER_ALIAS, os.path.join(root, "loader.py"))
        if spec is None or spec.loader is None:
            raise ImportError(f"cannot load {root}/loader.py")
        loader = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(loader)
        sys.modules[LOADER_ALIAS] = loader
    return loader.private_package(PIPELINE_ALIAS, root, module)


_run = _pipeline("run")
_outputs = _pipeline("outputs")
build_parser = _pipeline("args").build_parser
main = _run.main
purge_session_tempdir = _pipeline("interrupts").purge_session_tempdir
parse_frames, output_path = _outputs.parse_frames, _outputs.output_path
name_digits, turbidity_output_path = _outputs.name_digits, _outputs.turbidity_output_path

if __name__ == "__main__":
    _run.script_main()
