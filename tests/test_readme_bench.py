"""``./dev.sh bench readme`` (benchmarks/readme.py): the README's speed table from the benchmarks' own results."""

from pathlib import Path

import pytest

from benchmarks.__main__ import main
from benchmarks.readme import END, START, machine, replace_block, speed_table
from core.errors import KasumiInputError

ROOT = Path(__file__).resolve().parents[1]


def _estimate_row(name, model, est, med, kind="real", **answer):
    return {
        "path": f"/x/{name}", "kind": kind, "sky_model_asked": model, "tree": "this", "rounds": 5,
        "estimate_s": est, "estimate_median_s": med, "imread_s": 0.011, "imread_median_s": 0.012,
        "ratio": est / 0.011, **answer,
    }  # fmt: skip


def _group_row(blender, source, cost_min, cost_median, comp_ratio_median):
    return {
        "blender": blender, "source": source, "cost_min_s": cost_min, "cost_median_s": cost_median,
        "f12_muted_min_s": 0.74, "f12_muted_median_s": 0.76, "comp_group_min_s": 0.2, "comp_group_median_s": 0.21,
        "comp_stock_min_s": 0.06, "comp_stock_median_s": 0.07, "comp_ratio_min": 0.2 / 0.06,
        "comp_ratio_median": comp_ratio_median,
    }  # fmt: skip


RESULTS = {
    "cold": {
        "summary": [
            {
                "file": "skippd",
                "cold_min_s": 0.545,
                "cold_median_s": 0.561,
                "floor_min_s": 0.195,
                "floor_median_s": 0.215,
                "ratio_min": 0.545 / 0.195,
                "ratio_median": 0.561 / 0.215,
            }
        ]
    },
    "estimate": {
        "single_estimates": [
            _estimate_row(
                "stanford_skippd_20170520080000.jpg",
                "preetham",
                0.268,
                0.272,
                members=5,
                sky_model="preetham",
                forked_rounds=5,
            ),
            _estimate_row(
                "uceeb_20180321085500_11.jpg",
                "preetham",
                0.22,
                0.23,
                members=5,
                sky_model="preetham",
                forked_rounds=3,
            ),
            _estimate_row(
                "stanford_skippd_20170520080000.jpg", "auto", 0.500, 0.508, members=5, sky_model="hosek-wilkie"
            ),
            _estimate_row("sunrise.exr", "preetham", 0.054, 0.055, members=1, sky_model="preetham"),
            _estimate_row("city.exr", "preetham", 0.056, 0.057, refused="grey"),
            _estimate_row("studio.exr", "preetham", 0.059, 0.0615, refused="too little clear sky"),
            _estimate_row("bench_clear_T2.jpg", "preetham", 0.097, 0.098, kind="rendered", members=1),
        ]
    },
    "composite": {
        "fast_mpx_per_s": {"full": 111.0, "typical": 163.0, "empty": 1700.0},
        "baseline_mpx_per_s": {"full": 44.0, "typical": 72.0, "empty": 68.0},
    },
    "sequence": {
        "runs": [{"frames": 24, "size_px": 1536}],
        "seconds_min_1": 9.0,
        "seconds_median_1": 9.2,
        "seconds_min_2": 5.2,
        "seconds_median_2": 5.3,
        "speedup_seconds_min": 9.0 / 5.2,
        "speedup_seconds_median": 9.2 / 5.3,
    },
    "group": {
        "cost": [
            _group_row("4.5.15", "color", 0.24, 0.27, comp_ratio_median=3.0),
            _group_row("4.5.15", "sky", 0.10, 0.12, comp_ratio_median=1.9),
            _group_row("5.3.1", "color", 0.05, 0.08, comp_ratio_median=1.5),
        ]
    },
}
MACHINE = {"date": "2026-12-22 10:00 UTC", "commit": "abc1234", "cpu": "Some CPU", "cores": 2, "memory": "24 GiB",
           "system": "Linux 6", "python": "3.11.7", "load1": 0.5}  # fmt: skip


def _row(table, start):
    lines = [ln for ln in table.splitlines() if ln.startswith("| " + start)]
    assert len(lines) == 1, (start, table)
    return [c.strip() for c in lines[0].strip("|").split("|")]


def test_table_judges_each_median_against_its_target():
    t = speed_table(RESULTS, MACHINE, {**MACHINE, "load1": 0.7})
    assert "Some CPU, 2 cores, 24 GiB" in t and "0.50 before and 0.70 after" in t and "abc1234" in t
    assert _row(t, "cold `kasumi estimate --json`, SKIPP'D")[1:] == [
        "0.55 / 0.56 s", "`python -c 'import numpy, cv2; cv2.imread(f)'` 0.20 / 0.21 s", "2.79× / 2.61×",
        "≤ 3× the floor", "yes",
    ]  # fmt: skip
    skippd = _row(t, "warm estimate, SKIPP'D")
    assert skippd[0].endswith("(5 members, 2 processes)") and skippd[1] == "268 / 272 ms" and skippd[-1] == "**no**"
    assert _row(t, "warm estimate, UCEEB")[0].endswith("(5 members, 2 processes in 3 of 5 rounds)")
    assert _row(t, "warm estimate, bpy `sunrise.exr`")[0].endswith("(1 member)")  # no fork: no word of one
    assert _row(t, "warm estimate, bpy `sunrise.exr`")[-1] == "yes"
    auto = _row(t, "the same, `--sky-model auto` (kept: hosek-wilkie)")
    assert auto[3] == "1.87× Preetham (median)" and auto[-1] == "**no**"
    refusal = _row(t, "a refusal")
    assert refusal[1] == "56–62 ms (studio the slowest)" and refusal[-1] == "**no**"  # studio's median 61.5 ms > 60
    assert _row(t, "warm estimate, the bench's rendered 2048 px skies as JPEG")[-1] == "**no**"
    eq2 = _row(t, "Eq. 2 on a 1920×1080 frame in numpy (full cover, typical cover)")
    assert eq2[1:4] == ["111, 163 Mpx/s (best)", "planar numpy, the same table: 44, 72 Mpx/s", "2.5×, 2.3×"]
    assert _row(t, "`kasumi estimate-sequence --workers 2`")[3:] == ["1.73× / 1.74× faster", "≥ 1.7×", "yes"]
    g45 = _row(t, "the node group's cost per 1080p F12 (Cycles, 1 sample), bpy 4.5.15")
    assert g45[1] == "Color +0.24 / +0.27 s, Sky +0.10 / +0.12 s" and g45[-2:] == ["≤ 0.15 s", "**no**"]
    assert _row(t, "the compositor alone, bpy 4.5.15")[3:] == ["Color 3.3× / 3.0×, Sky 3.3× / 1.9×", "≤ 2×", "**no**"]
    assert _row(t, "the node group's cost per 1080p F12 (Cycles, 1 sample), bpy 5.3.1")[-2:] == ["≤ 0.10 s", "yes"]
    assert _row(t, "the compositor alone, bpy 5.3.1")[-1] == "yes"


def test_a_bench_not_run_has_no_rows():
    t = speed_table({"cold": RESULTS["cold"]}, MACHINE, MACHINE)
    assert "cold `kasumi" in t and "node group" not in t and "warm estimate" not in t


def test_block_replaced_between_the_markers_only():
    text = f"# T\n\nbefore\n{START}\nold table\n{END}\nafter\n"
    out = replace_block(text, "| new |")
    assert out == f"# T\n\nbefore\n{START}\n| new |\n{END}\nafter\n"
    assert replace_block(out, "| newer |") == f"# T\n\nbefore\n{START}\n| newer |\n{END}\nafter\n"


@pytest.mark.parametrize("text", ["no markers", f"{END}\n{START}\n", f"{START} only"])
def test_missing_markers_are_an_input_error(text):
    with pytest.raises(KasumiInputError, match="markers"):
        replace_block(text, "x")


def test_missing_markers_refused_before_any_benchmark_runs(tmp_path, capsys):
    readme = tmp_path / "README.md"
    readme.write_text("# no table here\n")
    rc = main(["readme", "--readme", str(readme), "--out", str(tmp_path / "b")])
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1 and "markers" in err
    assert not (tmp_path / "b").exists() and readme.read_text() == "# no table here\n"


def test_the_readme_has_the_markers():
    replace_block((ROOT / "README.md").read_text(encoding="utf-8"), "x")


def test_machine_names_what_it_ran_on():
    m = machine()
    assert m["cores"] >= 1 and m["python"] and m["date"].endswith("UTC") and m["load1"] >= 0
