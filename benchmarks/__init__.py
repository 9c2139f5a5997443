"""
Kasumi's benchmarks (outside the shipped package, as pvlib keeps its own)
=========================================================================

``./dev.sh bench NAME [ARGS]`` runs ``python -m benchmarks NAME [ARGS]`` in
``.venv``. Each module registers one benchmark with ``add_parser(subparsers)``
(its ``func`` returns a result dict, its ``summary`` prints the table); each
prints numbers, writes CSV (and a PNG plot) under ``out/bench/`` and compares
against a baseline measured in the same run. Nothing here ships in the
extension zip or the wheel, and ``core/`` never imports from here.

- :mod:`.estimate`: run time against turbidity error (rendered skies, real captures).
- :mod:`.composite`: attenuation accuracy and Eq. 2 compositing throughput.
- :mod:`.recomposite`: the Blender side (``blender_recomposite.py`` under bpy).
- :mod:`.sequence`: ``estimate-sequence --workers 2`` against ``--workers 1`` (frames per second).
- :mod:`.cold`: a cold ``kasumi estimate`` process against the numpy + OpenCV import-and-decode floor.
- :mod:`.group`: the node group's per-frame cost (F12 with it against it muted) and Set Up at 8K/4K.
- :mod:`.readme`: runs the ones a user feels and writes the README's speed table from their results.
"""

BENCHMARKS = ("estimate", "composite", "recomposite", "sequence", "cold", "group", "readme")
"""Modules of this package that register a benchmark each."""
