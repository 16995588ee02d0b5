"""``railvib tune`` on a processed sample run: tune.json, honest refusals, exit 2 on bad input."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from pipeline.commands.cli import main
from pipeline.fit.frame_csd import FRAME_CSD, read_frame_csd

ROOT = Path(__file__).resolve().parents[2]
SAMPLE = ROOT / "data" / "sample"


@pytest.fixture(scope="module")
def processed(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("tune_out")
    runs = [str(SAMPLE / "hd250_day1.mcap"), str(SAMPLE / "hd250_day3.mcap")]
    args = ["process", *runs, "-c", str(SAMPLE / "campaign.toml")]
    assert main([*args, "-o", str(out), "--no-report", "--no-rerun", "-q", "--workers", "1"]) == 0
    return out / "hd250_day1"


def test_frame_csd_is_stored_and_hermitian(processed: Path) -> None:
    meta, vehicle, equipment, arrays = read_frame_csd(processed / FRAME_CSD)
    lat = meta["directions"]["lateral"]
    assert lat["inputs"] == ["bogie1.y", "bogie2.y"]
    assert [f["channel"] for f in lat["floor"]][:1] == ["cb_conv_lat"]
    s = arrays["lateral_csd"]
    assert np.allclose(s, np.conj(np.swapaxes(s, 1, 2)))  # S_dc = conj(S_cd)
    assert "skipped" in meta["directions"]["vertical"]  # the sample has no vertical frames
    assert vehicle.carbody_mass_kg == 28800.0 and equipment[0].name == "converter"


def test_tune_writes_tune_json_and_says_what_is_missing(processed: Path, capsys) -> None:
    assert main(["tune", str(processed), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc == json.loads((processed / "tune.json").read_text())
    (conv,) = [e for e in doc["results"] if e["equipment"] == "converter"]
    assert conv["direction"] == "lateral" and conv["type"] == "A"
    fit = json.loads((processed / "fit.json").read_text())
    (row,) = [
        r for r in fit["equipment"] if r["name"] == "converter" and r["direction"] == "lateral"
    ]
    assert conv["current"]["frequency_hz"] == row["suspension_frequency_hz"]
    lo, hi = conv["limits"]["frequency_hz"]
    for key in ("optimum", "robust"):
        assert lo <= conv[key]["frequency_hz"] <= hi
        assert conv[key]["floor_weighted_rms_ms2"] <= conv["current"]["floor_weighted_rms_ms2"]
    a, b = conv["optimum"]["improvement_ci_pct"]
    assert a <= conv["optimum"]["improvement_pct"] <= b
    # the scenarios: the identified model and the four corners of the diamond mode's intervals
    (mode,) = [m for m in fit["carbody_modes"] if m["name"] == "diamond"]
    corners = [
        f"diamond {f:.4g} Hz {z:.3g}"
        for f in mode["frequency_ci95_hz"]
        for z in mode["damping_ratio_ci95"]
    ]
    assert conv["scenarios"] == ["identified", *corners]
    missing = {(m["equipment"], m["direction"]): m["reasons"] for m in doc["missing"]}
    assert any("no bogie_frame vertical channel" in r for r in missing[("converter", "vertical")])
    assert any("not identified" in r for r in missing[("battery", "lateral")])


def test_bad_input_exits_2_with_one_line(processed: Path, tmp_path: Path, capsys) -> None:
    assert main(["tune", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("railvib: error:") and "fit.json" in err[0]
    assert main(["tune", str(processed), "--equipment", "nosuch"]) == 2
    assert "nosuch" in capsys.readouterr().err


def test_query_tune_view(processed: Path) -> None:
    from pipeline.results import open_results

    assert main(["tune", str(processed)]) == 0
    doc = json.loads((processed / "tune.json").read_text())
    with open_results(processed) as res:
        rows = res.sql("SELECT * FROM tune ORDER BY name, direction, mount")
    conv = rows[(rows["name"] == "converter") & (rows["direction"] == "lateral")]
    assert sorted(conv["mount"]) == ["current", "optimum", "robust", "rule"]
    (entry,) = [e for e in doc["results"] if e["equipment"] == "converter"]
    opt = conv[conv["mount"] == "optimum"].iloc[0]
    assert opt["frequency_hz"] == entry["optimum"]["frequency_hz"]
    assert opt["improvement_ci95_lo_pct"] == entry["optimum"]["improvement_ci_pct"][0]
    missing = rows[rows["missing"].notna() & rows["mount"].isna()]
    assert len(missing) == len(doc["missing"])


def test_campaign_report_has_the_tuning_map(processed: Path) -> None:
    from pipeline.outputs.campaign_report import build_campaign_report

    html = build_campaign_report(processed.parent)
    assert "Mount tuning (runs pooled)" in html
    assert "Mount tuning: predicted floor rms" in html  # the figure's title
    assert "Not tuned: battery (lateral)" in html


def test_campaign_report_of_one_run_points_to_its_report(processed: Path, tmp_path: Path) -> None:
    import shutil

    from pipeline.outputs.campaign_report import build_campaign_report

    shutil.copytree(processed, tmp_path / processed.name)
    html = build_campaign_report(tmp_path)
    assert f"its mount tuning is in {processed.name}/report.html" in html
    assert "Mount tuning: predicted floor rms" not in html  # not computed twice


def test_tune_figure_draws_the_grid_and_marks_the_mounts() -> None:
    from pipeline.outputs.tune_figure import tune_figure

    f = [5.0, 6.0, 7.0]
    z = [0.05, 0.1]
    rms = [[3.0, 1.0, 2.0], [4.0, 2.0, 3.0]]
    entry = {
        "equipment": "box",
        "direction": "lateral",
        "type": "C",
        "contour": {"frequency_hz": f, "damping_ratio": z, "floor_weighted_rms_ms2": rms},
        "current": {"frequency_hz": 5.0, "damping_ratio": 0.1},
        "optimum": {"frequency_hz": 6.0, "damping_ratio": 0.05},
        "robust": {"missing": "not computed"},
        "rule": {"frequency_hz": 6.5, "damping_ratio": 0.01},
    }
    ax = tune_figure([entry]).axes[0]
    bars = [s for s in ax.series if s.kind == "hbar"]
    assert [float(b.y[0]) for b in bars] == pytest.approx([0.05, 0.1], abs=1e-12)
    # the lowest rms (1.0, 6 Hz at 5 %) takes the scale's first colour, the highest its last
    assert bars[0].style["colors"][1] == ax.colorbar.color(1.0) == ax.colorbar.stops[0].lower()
    assert bars[1].style["colors"][0] == ax.colorbar.stops[-1].lower()
    marks = {s.label: (float(s.x[0]), float(s.y[0])) for s in ax.series if s.kind == "markers"}
    assert marks == {"current": (5.0, 0.1), "optimum": (6.0, 0.05), "seed's rule": (6.5, 0.01)}


def test_an_unresolved_mode_is_missing_not_defaulted(processed: Path) -> None:
    from dataclasses import replace

    from pipeline.tune.cases import case, load_run

    pr = load_run(processed)
    fit = json.loads(json.dumps(pr.fit))
    for m in fit["carbody_modes"]:
        m["status"] = "unresolved"
    got = case(replace(pr, fit=fit), "converter", "lateral")
    assert isinstance(got, list)
    assert "car-body mode 'diamond' (lateral) not identified (unresolved)" in got
    assert not isinstance(case(pr, "converter", "lateral"), list)  # as identified: tuned


@pytest.mark.parametrize(
    "broken",
    ["fit_syntax", "fit_list", "npz_truncated", "npz_without_csd"],
)
def test_corrupt_run_files_exit_2_naming_the_file(
    processed: Path, tmp_path: Path, capsys, broken: str
) -> None:
    import shutil

    run = tmp_path / "run"
    shutil.copytree(processed, run)
    if broken == "fit_syntax":
        (run / "fit.json").write_text("{", encoding="utf-8")
    elif broken == "fit_list":
        (run / "fit.json").write_text("[1, 2]", encoding="utf-8")
    elif broken == "npz_truncated":
        data = (processed / FRAME_CSD).read_bytes()
        (run / FRAME_CSD).write_bytes(data[:500])
    else:
        with np.load(processed / FRAME_CSD) as z:
            arrays = {k: z[k] for k in z.files if k != "lateral_csd"}
        np.savez_compressed(run / FRAME_CSD, **arrays)
    assert main(["tune", str(run)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    name = "fit.json" if broken.startswith("fit") else FRAME_CSD
    assert len(err) == 1 and err[0].startswith("railvib: error:") and name in err[0], err


def test_a_floor_channel_without_position_is_said_not_dropped(tmp_path: Path) -> None:
    """A lateral car_body channel with no model position is not in the floor rms and says so."""
    text = (SAMPLE / "campaign.toml").read_text(encoding="utf-8")
    block = (
        'name = "cb_conv_long"\nsource = "/carbody/floor_converter/accel:x"\nrole = "car_body"\n'
    )
    old = block + 'direction = "longitudinal"\nunit = "g"\nposition_m = 12.0\n'
    assert old in text
    # the longitudinal floor channel relabelled as a lateral one without a position
    text = text.replace(old, block + 'direction = "lateral"\nunit = "g"\n')
    cfg = tmp_path / "campaign.toml"
    cfg.write_text(text, encoding="utf-8")
    out = tmp_path / "out"
    args = ["process", str(SAMPLE / "hd250_day1.mcap"), "-c", str(cfg), "-o", str(out)]
    assert main([*args, "--no-report", "--no-rerun", "-q", "--workers", "1"]) == 0
    meta = read_frame_csd(out / "hd250_day1" / FRAME_CSD)[0]
    assert meta["directions"]["lateral"]["floor_left_out"] == ["cb_conv_long"]
    assert main(["tune", str(out / "hd250_day1"), "--equipment", "converter"]) == 0
    doc = json.loads((out / "hd250_day1" / "tune.json").read_text())
    (conv,) = [e for e in doc["results"] if e["direction"] == "lateral"]
    assert [f["channel"] for f in conv["current"]["floor"]] == ["cb_conv_lat"]
    assert any("cb_conv_long" in a and "not in the floor rms" in a for a in conv["assumed"])


def test_runs_scenarios_pair_by_corner_when_an_interval_is_unbounded(processed: Path) -> None:
    """A run whose mode damping interval is null has the same corners as one where it is not."""
    from dataclasses import replace

    from pipeline.tune.cases import case, load_run

    pr = load_run(processed)
    fit = json.loads(json.dumps(pr.fit))
    (mode,) = [m for m in fit["carbody_modes"] if m["name"] == "diamond"]
    mode["damping_ratio_ci95"] = None
    full, open_ = (
        case(pr, "converter", "lateral"),
        case(replace(pr, fit=fit), "converter", "lateral"),
    )
    assert len(open_.scenarios) == len(full.scenarios) == 5
    for a, b in zip(full.scenarios[1:], open_.scenarios[1:], strict=True):
        (ma,), (mb,) = a.vehicle.modes_in("lateral"), b.vehicle.modes_in("lateral")
        assert ma.frequency_hz == mb.frequency_hz  # the same frequency corner
        assert mb.damping_ratio == mode["damping_ratio"]  # the damping not varied
    assert any("damping interval unbounded" in x for x in open_.assumed)


def test_a_run_without_vehicle_says_so(processed: Path, tmp_path: Path, capsys) -> None:
    """No ``[vehicle]``: fit.json's skipped reason, not a "process it again" that cannot help."""
    import shutil

    run = tmp_path / "run"
    shutil.copytree(processed, run)
    (run / FRAME_CSD).unlink()
    fit = {"skipped": [{"reason": "no [vehicle] table in the config: nothing identified"}]}
    (run / "fit.json").write_text(json.dumps(fit), encoding="utf-8")
    assert main(["tune", str(run)]) == 2
    (err,) = capsys.readouterr().err.strip().splitlines()
    assert err.startswith("railvib: error:") and "fit.json" in err and "[vehicle]" in err
    (run / "fit.json").write_text(json.dumps({"skipped": []}), encoding="utf-8")
    assert main(["tune", str(run)]) == 2
    assert "frame_csd.npz: missing" in capsys.readouterr().err


def test_pooled_runs_that_state_another_mass_or_limits_say_whose_are_used(processed: Path) -> None:
    """Pooling runs whose converter differs: the first run's mass and limits, and tune.json says so."""
    from dataclasses import replace

    from pipeline.tune.cases import load_run
    from pipeline.tune.document import tune_pair

    pr = load_run(processed)
    heavier = [
        replace(e, mass_kg=e.mass_kg * 1.1) if e.name == "converter" else e for e in pr.equipment
    ]
    meta = json.loads(json.dumps(pr.meta))
    meta["limits"].setdefault("converter", {})["mount_stroke_mm"] = 1.0
    other = replace(pr, folder=pr.folder.with_name("other"), equipment=heavier, meta=meta)
    same, _ = tune_pair(
        [pr, replace(pr, folder=pr.folder.with_name("twin"))], "converter", "lateral", False
    )
    assert not any("states" in a for a in same["assumed"])
    entry, _ = tune_pair([pr, other], "converter", "lateral", False)
    notes = [a for a in entry["assumed"] if "'other' states" in a]
    assert len(notes) == 2 and "kg" in notes[0] and "limits" in notes[1]
