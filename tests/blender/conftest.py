"""Fixtures of the Blender tests (the runner and interpreters are in bpy_harness.py).

- ``synthetic_sky``: a small Preetham fisheye sky (linear EXR) for the estimate tests.
"""

from __future__ import annotations

import pytest

collect_ignore = ["bpy_checks.py", "check_io.py", "fixtures"]
collect_ignore_glob = ["*_checks.py"]
"""bpy_checks.py and every ``*_checks.py`` it imports import bpy: they only ever run in a subprocess, never in
pytest's process (--doctest-modules would import them); so does the fixture generator in fixtures/."""


@pytest.fixture(scope="session")
def synthetic_sky(tmp_path_factory):
    """A 256 px Preetham fisheye sky (T = 3.0, sun zenith 45 deg, azimuth 120 deg) as linear EXR."""
    import numpy as np

    from core.fisheye import FisheyeCamera
    from core.io import write_exr
    from core.sky.preetham import render_fisheye_sky

    d = tmp_path_factory.mktemp("kasumi_sky")
    cam = FisheyeCamera.centered(256, 256)
    rgb = render_fisheye_sky(cam, 3.0, np.radians(45.0), np.radians(120.0))
    path = d / "sky_T3.exr"
    write_exr(path, np.asarray(rgb, np.float32))
    return {"path": str(path), "turbidity": 3.0, "sun_zenith_deg": 45.0, "sun_azimuth_deg": 120.0}
