"""Match the Lighting on every supported Blender (4.2, 4.5, 5.0, 5.3): the issue's proof.

- the Sun lamp points within 0.1 deg of the estimated sun;
- a Cycles render of a white plane, once lit by the lamp alone and once by the world alone, gives a
  sun/sky ratio within 10 % of the Preetham model's (core.sky.sunlight, computed here independently
  of the add-on's numbers), for the default sky (5.x: MULTIPLE_SCATTERING, 4.x: NISHITA, at T's aerosol
  optical depth) and for the Preetham and Hosek / Wilkie textures of the preferences;
- Blender's physical sky at densities and suns off the table's grid: the densities Kasumi fits to its samples
  give a sky whose luminance ratios are within 3 % and whose xy is within 0.005 over the upper hemisphere;
- it leaves an undo step (ed.undo returns to the state just before it, ed.redo brings it back);
- it reports what it changed, keeps the artist's world, and refuses in one line before changing anything.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from .bpy_harness import INTERPRETERS, LINES, run_check

CASES = [(3.0, 30.0, 135.0), (7.0, 65.0, 250.0), (14.0, 45.0, 10.0)]
"""(T, sun zenith, sun azimuth): clear, hazy with a low sun, and above the Sky Texture's T = 10 limit."""


def _towards(zenith_deg, azimuth_deg, north_deg=0.0):
    z, a = math.radians(zenith_deg), math.radians(azimuth_deg + north_deg)
    return np.array([math.sin(z) * math.sin(a), math.sin(z) * math.cos(a), math.cos(z)])


PHYSICAL = {5: "MULTIPLE_SCATTERING", 4: "NISHITA"}
"""The default sky per Blender major version."""


def _sky_towards(sky):
    """The sun direction of a MULTIPLE_SCATTERING / NISHITA texture (blender_notes.md section 6)."""
    el, rot = sky["sun_elevation"], sky["sun_rotation"]
    return np.array([math.sin(rot) * math.cos(el), math.cos(rot) * math.cos(el), math.sin(el)])


def _run_match(python, tmp_path, T, zen, az, sky_texture=None):
    from core.sky.sunlight import sun_sky_ratio

    args = {"turbidity": T, "sun_zenith_deg": zen, "sun_azimuth_deg": az, "dir": str(tmp_path), "samples": 16}
    if sky_texture:
        args["sky_texture"] = sky_texture
    r = run_check(python, "match_lighting", args)
    model = sun_sky_ratio(T, math.radians(zen))
    print(
        f"Blender {'.'.join(map(str, r['version']))} {r['sky']['sky_type']} T={T} zenith {zen}: lamp aim error "
        f"{r['angle_deg']:.2e} deg, rendered sun/sky {r['ratio']:.4f}, model {model:.4f} "
        f"({100 * (r['ratio'] / model - 1):+.2f} %)"
    )
    assert r["ret"] == ["FINISHED"] and r["ret2"] == ["FINISHED"]
    assert r["angle_deg"] < 0.1
    assert r["ratio"] == pytest.approx(model, rel=0.10)
    assert r["world"] == "Kasumi Sky"
    assert r["artist_world_kept"] and r["worlds"] == ["Artist World", "Kasumi Sky"]
    assert r["lamps"] == ["Kasumi Sun"], "a second run updates the lamp, it does not add one"
    return r


@pytest.mark.parametrize("case", CASES, ids=["T3", "T7-low-sun", "T14-clamped-sky"])
@pytest.mark.parametrize("python", INTERPRETERS)
def test_match_lighting_ratio_and_aim(python, case, tmp_path):
    """The default sky: this Blender's physical sky, sun along the estimate, densities from the table."""
    from core.sky.blender_sky import DENSITY_PROPERTY, SKY_ALTITUDE_M, densities_for_turbidity

    T, zen, az = case
    r = _run_match(python, tmp_path, T, zen, az)
    sky = r["sky"]
    kind = PHYSICAL[r["version"][0]]
    assert sky["sky_type"] == kind and sky["sun_disc"] is False
    np.testing.assert_allclose(_sky_towards(sky), _towards(zen, az), atol=1e-6)
    fit = densities_for_turbidity(kind, T, math.radians(zen))
    assert sky[DENSITY_PROPERTY[kind]] == pytest.approx(fit.aerosol_density, abs=1e-5)
    assert sky["air_density"] == pytest.approx(fit.air_density, abs=1e-5)
    assert sky["ozone_density"] == 1.0 and sky["altitude"] == SKY_ALTITUDE_M[kind]
    assert max(r["colour"]) == pytest.approx(1.0, abs=1e-3) and r["colour"][2] < r["colour"][0]
    assert r["lamp_angle"] == pytest.approx(math.radians(0.533), rel=0.01)
    # undoable, with a tooltip, and a report of what it changed
    assert r["bl_options"] == ["REGISTER", "UNDO"] and "sun/sky ratio" in r["description"]
    report = r["printed"]
    label = {"MULTIPLE_SCATTERING": "Multiple Scattering", "NISHITA": "Nishita"}[kind]
    for words in (
        "Sun lamp 'Kasumi Sun' created",
        "world 'Kasumi Sky' created",
        "'Artist World' kept",
        f"T = {T:.3f}",
        "exposure left alone",
        "sun/sky illuminance",
        f"sky: {label} Sky Texture",
        f"luminance ratios {100 * fit.luminance_rms:.1f} % RMS",
    ):
        assert words in report, (words, report)
    assert r["status"].startswith("Sun ") and "Kasumi Sky" in r["status"] and "sky vs Preetham" in r["status"]


@pytest.mark.parametrize("python", INTERPRETERS)
def test_match_lighting_legacy_skies_of_the_preferences(python, tmp_path):
    """Preferences > Sky Texture: Preetham at T (T = 10 at the model's brightness above it), Hosek / Wilkie at
    the T whose Preetham-equivalent is T; both with the model's sun/sky ratio."""
    from core.sky.models import preetham_equivalent_turbidity

    for T, zen, az in ((3.0, 30.0, 135.0), (14.0, 45.0, 10.0)):
        r = _run_match(python, tmp_path, T, zen, az, sky_texture="PREETHAM")
        sky = r["sky"]
        assert sky["sky_type"] == "PREETHAM" and sky["turbidity"] == pytest.approx(min(T, 10.0), abs=1e-5)
        np.testing.assert_allclose(sky["sun_direction"], _towards(zen, az), atol=1e-6)
        assert (r["sky_strength"] > 1.0) == (T > 10.0)
        assert "sky: Preetham Sky Texture" in r["printed"]
    T, zen, az = 2.2, 40.0, 300.0
    r = _run_match(python, tmp_path, T, zen, az, sky_texture="HOSEK_WILKIE")
    sky = r["sky"]
    assert sky["sky_type"] == "HOSEK_WILKIE" and sky["ground_albedo"] == pytest.approx(0.3)
    assert preetham_equivalent_turbidity(sky["turbidity"], math.radians(zen)) == pytest.approx(T, abs=0.01)
    np.testing.assert_allclose(sky["sun_direction"], _towards(zen, az), atol=1e-6)
    assert "sky: Hosek / Wilkie Sky Texture" in r["printed"]


OFF_GRID = {
    "NISHITA": [(8.0, 0.8, 1.15, 30.0), (25.0, 2.0, 0.85, 200.0), (42.0, 3.2, 1.2, 110.0), (65.0, 5.0, 0.9, 300.0)],
    "MULTIPLE_SCATTERING": [
        (8.0, 3.5, 1.15, 30.0),
        (25.0, 10.0, 0.85, 200.0),
        (42.0, 22.0, 1.2, 110.0),
        (65.0, 45.0, 0.9, 300.0),
    ],
}
"""(sun elevation, aerosol/dust density, air density, sun rotation), none on the table's grid (T about 1.5-4 by the
optical depth: 5.x's aerosol is thinner per unit)."""


@pytest.mark.parametrize("python", INTERPRETERS)
def test_sky_densities_reproduce_off_grid_skies(python):
    """The issue's number: Blender's own sky, its samples fitted, the fitted sky against it over the upper
    hemisphere (to 85 deg zenith, the sun's surroundings included): luminance ratios within 3 %, xy within 0.005."""
    r = run_check(python, "sky_density_fit", {"cases": OFF_GRID})
    assert r["sky_type"] == PHYSICAL[r["version"][0]]
    for c in r["cases"]:
        print(
            f"Blender {'.'.join(map(str, r['version']))} {r['sky_type']} sun {c['case'][0]}°, density "
            f"{c['case'][1]}, air {c['case'][2]} -> fitted {c['fitted'][0]:.3f}, {c['fitted'][1]:.3f} "
            f"(fit residual {100 * c['residual'][0]:.2f} % / xy {c['residual'][1]:.4f}): over the hemisphere "
            f"luminance ratios within {100 * c['luminance_max']:.2f} %, xy within {c['xy_max']:.4f}"
        )
    assert all(c["luminance_max"] < 0.03 for c in r["cases"]), r["cases"]
    assert all(c["xy_max"] < 0.005 for c in r["cases"]), r["cases"]


@pytest.mark.parametrize("python", INTERPRETERS)
def test_match_lighting_keeps_an_hdri_world(python, tmp_path):
    from core.sky.sunlight import sun_sky_ratio

    T, zen, az, L = 4.0, 40.0, 200.0, 0.25
    r = run_check(
        python,
        "match_lighting_hdri",
        {
            "turbidity": T,
            "sun_zenith_deg": zen,
            "sun_azimuth_deg": az,
            "radiance": L,
            "dir": str(tmp_path),
            "samples": 16,
        },
    )
    model = sun_sky_ratio(T, math.radians(zen))
    print(
        f"Blender {'.'.join(map(str, r['version']))} HDRI world: rendered sun/sky {r['ratio']:.4f}, "
        f"model {model:.4f} ({100 * (r['ratio'] / model - 1):+.2f} %)"
    )
    assert r["ret"] == ["FINISHED"] and r["world"] == r["hot_world"]
    assert "Kasumi Sky" not in r["worlds"], "an HDRI world is kept, no Preetham world is made"
    assert r["ratio"] == pytest.approx(model, rel=0.10)
    # the uniform sky (radiance L, Background strength 2) gives 2 pi L on a horizontal plane
    y_c = float(np.dot(r["colour"], [0.2126, 0.7152, 0.0722]))
    assert r["energy"] * y_c * math.cos(math.radians(zen)) == pytest.approx(model * 2 * math.pi * L, rel=0.03)
    assert "kept the world 'HDRI World'" in r["printed"] and "north offset 30.0°" in r["printed"]
    # an HDRI whose own sun outshines the model's: the lamp is switched off rather than doubling the sun
    assert r["ret_hot"] == ["FINISHED"] and r["energy_hot"] == 0.0
    assert "the lamp is off" in r["printed_hot"]


@pytest.mark.parametrize("python", INTERPRETERS)
def test_match_lighting_is_one_undo_step(python):
    r = run_check(python, "match_lighting_undo")
    assert r["ret"] == ["FINISHED"]
    assert r["after"] == {"lamp": True, "world": "Kasumi Sky"}
    # back to just before the operator: the marker added before it is still there (so the operator pushed
    # its own step, rather than undo jumping further back), the lamp and the world change are gone
    assert r["undone"] == {"lamp": False, "marker": True, "world": "Artist World", "status": ""}
    assert r["redone"] == {"lamp": True, "world": "Kasumi Sky"}


@pytest.mark.parametrize("python", INTERPRETERS)
def test_match_lighting_reads_the_sun_position_add_on(python):
    """Kasumi has no sun (no estimate, Sun from Image): place, time, zone, daylight saving and north come from
    the Sun Position add-on's scene settings (registered here under its property names)."""
    from core.sun.position import solar_position

    sp = {
        "latitude": 35.68,
        "longitude": 139.77,
        "year": 2026,
        "month": 6,
        "day": 21,
        "time": 9.5,
        "UTC_zone": 8.0,
        "use_daylight_savings": True,
        "north_offset": math.radians(20.0),
    }
    r = run_check(python, "match_lighting_sun_position", {"sun_position": sp, "turbidity": 3.0})
    assert r["ret"] == ["FINISHED"], r["printed"]
    pos = solar_position("2026-06-21T09:30:00+09:00", 35.68, 139.77)
    expected = _towards(float(pos.zenith_deg), float(pos.azimuth_deg), 20.0)
    angle = math.degrees(math.acos(min(1.0, float(np.dot(r["towards_sun"], expected)))))
    assert angle < 0.1
    np.testing.assert_allclose(_sky_towards(r["sky"]), expected, atol=1e-5)
    assert "the Sun Position add-on's place and time" in r["printed"]
    assert "North Offset (20.0°)" in r["printed"]


@pytest.mark.parametrize("python", INTERPRETERS)
def test_match_lighting_refuses_in_one_line(python):
    r = run_check(python, "match_lighting_refusals")
    errors = r["errors"]
    assert "no turbidity estimated yet: click Estimate Turbidity first" in errors["no_sun"]
    assert "below the horizon" in errors["below_horizon"]
    assert "negative sky luminance" in errors["low_T"]
    assert "exists and is not a Sun lamp" in errors["name_taken"]
    assert all(e.startswith("error: ") and "Traceback" not in e for e in errors.values())
    assert r["world"] == "Artist World" and r["worlds"] == ["Artist World"] and r["lamps"] == []
    assert r["status"] == ""


def _exif_jpeg(path, exposure_time, f_number, iso):
    """A small grey JPEG with an EXIF block holding ExposureTime, FNumber and ISOSpeedRatings."""
    import struct

    import cv2
    import numpy as np

    _ok, buf = cv2.imencode(".jpg", np.full((36, 64, 3), 120, np.uint8))
    ifd0, exif = 8, 8 + 2 + 12 + 4
    rats = exif + 2 + 3 * 12 + 4
    tiff = b"II*\x00" + struct.pack("<I", ifd0)
    tiff += struct.pack("<H", 1) + struct.pack("<HHII", 0x8769, 4, 1, exif) + struct.pack("<I", 0)
    tiff += (
        struct.pack("<H", 3)
        + struct.pack("<HHII", 0x829A, 5, 1, rats)
        + struct.pack("<HHII", 0x829D, 5, 1, rats + 8)
        + struct.pack("<HHIHH", 0x8827, 3, 1, iso, 0)
        + struct.pack("<I", 0)
    )
    tiff += struct.pack("<II", 1, round(1 / exposure_time)) + struct.pack("<II", round(f_number * 10), 10)
    body = b"Exif\x00\x00" + tiff
    data = buf.tobytes()
    path.write_bytes(data[:2] + b"\xff\xe1" + struct.pack(">H", len(body) + 2) + body + data[2:])
    return path


@pytest.mark.parametrize("python", INTERPRETERS)
def test_match_lighting_matches_the_plates_exposure(python, tmp_path):
    """1/250 s, f/8, ISO 100 clips at 78 N^2 / (0.65 S t) = 19 200 cd/m^2 (ISO 12232): lamp and sky x 0.868."""
    import cv2
    import numpy as np

    from core.io.exif import read_exif
    from core.sky.sunlight import blender_lighting, plate_light_scale

    exif = _exif_jpeg(tmp_path / "plate_exif.jpg", 1 / 250, 8.0, 100)
    assert read_exif(exif) == pytest.approx({"exposure_time": 0.004, "f_number": 8.0, "iso": 100})
    plain = tmp_path / "plate.jpg"
    cv2.imwrite(str(plain), np.full((36, 64, 3), 120, np.uint8))
    r = run_check(
        python,
        "match_lighting_exposure",
        {
            "turbidity": 3.0,
            "sun_zenith_deg": 30.0,
            "sun_azimuth_deg": 135.0,
            "with_exif": str(exif),
            "without_exif": str(plain),
        },
    )
    b = blender_lighting(3.0, np.radians(30.0), np.radians(135.0))
    k = plate_light_scale(1 / 250, 8.0, 100)
    assert k == pytest.approx(0.8681, abs=1e-4)
    assert r["exif"]["energy"] == pytest.approx(b.lamp_strength * k, rel=1e-5)
    # the sky (the default: this Blender's physical sky, whose strength the ratio tests check) scales with the lamp
    assert r["exif"]["sky_strength"] == pytest.approx(r["plain"]["sky_strength"] * k, rel=1e-5)
    assert "exposure matched to the background photo (1/250 s, f/8, ISO 100)" in r["exif"]["printed"]
    assert r["plain"]["energy"] == pytest.approx(b.lamp_strength, rel=1e-5)
    assert r["plain"]["sky_strength"] > 0
    assert "EXIF lacks exposure time, f-number, ISO" in r["plain"]["printed"]


@pytest.mark.parametrize("python", LINES)
def test_match_lighting_fits_blenders_sky_to_the_photos_sky(python, synthetic_sky, tmp_path):
    """Issue 21: after an estimate, Blender's physical sky takes the densities that fit the photo's own clear
    sky (the result's sky_profile) and reports that residual; once T is typed by hand, the T mapping."""
    from core.sky.blender_sky import DENSITY_PROPERTY, densities_for_turbidity, fit_densities

    r = run_check(
        python,
        "match_lighting_photo_sky",
        {
            "dir": str(tmp_path),
            "sky": synthetic_sky["path"],
            "sun_zenith_deg": synthetic_sky["sun_zenith_deg"],
            "sun_azimuth_deg": synthetic_sky["sun_azimuth_deg"],
        },
    )
    kind = PHYSICAL[r["version"][0]]
    assert r["T"] == pytest.approx(synthetic_sky["turbidity"], abs=0.05)
    p = r["profile"]
    values = [[math.nan if v is None else v for v in p[k]] for k in ("luminance", "x", "y")]
    assert sum(v is not None for v in p["luminance"]) >= 20 and p["sun_zenith_deg"] == pytest.approx(45.0)
    fit = fit_densities(kind, 90.0 - p["sun_zenith_deg"], *values)
    assert r["sky"][DENSITY_PROPERTY[kind]] == pytest.approx(fit.aerosol_density, abs=1e-4)
    assert r["sky"]["air_density"] == pytest.approx(fit.air_density, abs=1e-4)
    assert "fitted to the photo's clear sky" in r["printed"] and "sky vs photo" in r["status"], r["printed"]
    assert f"luminance ratios {100 * fit.luminance_rms:.1f} % RMS" in r["printed"]
    mapped = densities_for_turbidity(kind, r["T"] + 0.7, math.radians(r["estimated_zenith"]))
    assert r["sky2"][DENSITY_PROPERTY[kind]] == pytest.approx(mapped.aerosol_density, abs=1e-3)
    assert "fitted to the photo" not in r["printed2"]
