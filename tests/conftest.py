"""Shared pytest fixtures.

- ``sky_cache``: a session folder for generated test skies (or
  ``$KASUMI_SKY_CACHE`` to keep them between runs).
- ``blender_skies``: every Blender-rendered sky the estimator tests use,
  rendered once per session in ONE bpy subprocess (tests/skyrender.py).
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

# (turbidity, sun zenith deg, sun azimuth deg): clean Preetham acceptance set
PREETHAM_CASES = [
    (1.7, 25.0, 30.0),
    (1.7, 60.0, 200.0),
    (2.0, 40.0, 100.0),
    (2.0, 75.0, 310.0),
    (3.0, 25.0, 250.0),
    (3.0, 50.0, 10.0),
    (4.0, 35.0, 140.0),
    (4.0, 75.0, 60.0),
    (6.0, 60.0, 170.0),
    (8.0, 30.0, 280.0),
    (8.0, 50.0, 90.0),
    (10.0, 40.0, 330.0),
    (10.0, 75.0, 220.0),
]
HOSEK_CASES = [(T, 45.0, 120.0) for T in (2.0, 3.0, 4.0, 6.0, 8.0, 10.0)] + [(3.0, 70.0, 300.0)]
SKY_SIZE = 384


@pytest.fixture(scope="session")
def sky_cache(tmp_path_factory):
    env = os.environ.get("KASUMI_SKY_CACHE")
    if env:
        Path(env).mkdir(parents=True, exist_ok=True)
        return Path(env)
    return tmp_path_factory.mktemp("skies")


@pytest.fixture(scope="session")
def blender_skies(sky_cache):
    """{("PREETHAM"|"HOSEK_WILKIE", T, sun_zenith, sun_azimuth): EXR path}."""
    from skyrender import SkySpec, render_skies

    probe = subprocess.run([sys.executable, "-c", "import bpy"], capture_output=True, timeout=120)
    if probe.returncode != 0:
        pytest.skip("the bpy module is not importable in this interpreter")
    keys = [("PREETHAM", *c) for c in PREETHAM_CASES] + [("HOSEK_WILKIE", *c) for c in HOSEK_CASES]
    specs = [SkySpec(k[0], k[1], k[2], k[3], size=SKY_SIZE, samples=4) for k in keys]
    paths = render_skies(specs, sky_cache, timeout=600)
    return dict(zip(keys, paths))
