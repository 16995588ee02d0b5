"""The HTML reports: self-contained, every event shown, "not computed" where a stage did not run."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest
from report_kit import EPISODES, event_table, fit_dict, quality_table, synthetic_run

from pipeline.outputs import builder, campaign_report, run_report
from pipeline.outputs import figure_data as fd
from pipeline.outputs import fit_curves as fc
from pipeline.tables import write_json_atomic, write_table

EXTERNAL = re.compile(r"""(?:src|href)\s*=\s*["']?\s*(?:https?:)?//""", re.I)


def _table_rows(html: str, name: str) -> list[str]:
    m = re.search(rf'<table class="data" data-name="{name}">(.*?)</table>', html, re.S)
    assert m, f"no table {name!r}"
    return re.findall(r"<tr class=\"[^\"]*\">(.*?)</tr>", m.group(1), re.S)


def _assert_self_contained(html: str) -> None:
    assert "data:image/png;base64," in html or "<svg" in html
    assert not EXTERNAL.search(html), EXTERNAL.search(html).group(0)
    assert "<link" not in html and "<script src" not in html
    assert "@import" not in html


def test_bare_run_renders_with_not_computed_sections(bare_ctx):
    out = run_report.write_report_stage(bare_ctx)
    assert out.stages[-1] == "report"
    assert not list(bare_ctx.out_dir.glob(".report.html.*"))  # the temporary file is gone
    html = (bare_ctx.out_dir / "report.html").read_text(encoding="utf-8")
    assert html.startswith("<!DOCTYPE html>")
    _assert_self_contained(html)
    assert html.count('<svg xmlns="http://www.w3.org/2000/svg"') >= 2  # overview, raw-rate spectra
    for what in ("Hunting detection", "Identification (fit.json)", "Comfort", "Coupling table"):
        assert f"{what}: {builder.NOT_COMPUTED}" in html
    rows = _table_rows(html, "quality")
    assert len(rows) == len(bare_ctx.run.channels)
    assert sum("gap of 0.3 s" in r for r in rows) == 1
    assert re.search(r'<tr class="bad">[^<]*<td class="text">position</td>', html)


def test_every_event_is_shown_with_detail_figures(full_html):
    html = full_html
    _assert_self_contained(html)
    rows = _table_rows(html, "events")
    assert len(rows) == len(EPISODES)
    for k in range(1, len(EPISODES) + 1):
        assert f"<h3>Event {k}</h3>" in html
    # identified parameters with their CIs, the design verdict, the config and provenance
    fit_rows = _table_rows(html, "fit-equipment")
    assert len(fit_rows) == 1 and "[6.7, 6.9]" in fit_rows[0]
    assert '<tr class="good">' in html
    assert "Transmissibility: equipment over car body" in html
    assert "carbody_mass_kg&#34;: 30000.0" in html
    assert "synthetic" in html  # the channels' provenance steps
    assert "rerun-sdk" in html and "matplotlib" in html


def test_many_events_table_lists_all_and_figures_are_capped(bare_ctx):
    episodes = [(1.0 + 1.2 * i, 2.0 + 1.2 * i) for i in range(45)]
    tables = dict(bare_ctx.tables, events=event_table(bare_ctx.name, episodes))
    ctx = bare_ctx.with_stage("analysis", tables=tables)
    html = run_report.build_run_report(ctx, max_detail_events=1)
    assert len(_table_rows(html, "events")) == 45
    assert html.count("<h3>Event ") == 1
    strongest = sorted(range(1, 46), key=lambda k: -(10.0 + k))[:1]
    for k in strongest:  # peak_ms2 grows with the event number in the fixture
        assert f"<h3>Event {k}</h3>" in html
    assert "1 strongest of 45 events" in html
    assert len(html.encode()) < 3_000_000


def test_builder_escapes_text_and_formats_cells():
    b = builder.ReportBuilder("t <x>")
    b.add_table([{"a": 1.234567, "b": None, "c": [1.0, None], "d": "<b>"}], "tab", section="S")
    html = b.render()
    assert "<title>t &lt;x&gt;</title>" in html
    assert "1.235" in html and "[1, -]" in html and "&lt;b&gt;" in html


def test_minmax_downsample_keeps_extremes_and_bound():
    rng = np.random.default_rng(3)
    t = np.arange(100_003) / 500.0
    x = rng.normal(size=t.size)
    x[777] = 50.0
    x[5001] = -40.0
    td, xd = fd.minmax_downsample(t, x, 10_000)
    assert xd.size <= 10_000
    assert xd.max() == 50.0 and xd.min() == -40.0
    assert np.all(np.diff(td) >= 0)


def test_minmax_indices_keep_the_record_s_last_samples():
    """The samples after the last whole bin are a bin of their own, not dropped (a spike there
    was missing from the overview and the recording: up to 36 s of a 10-h lane at 500 Hz)."""
    x = np.zeros(11)
    x[10] = 5.0  # per = 6 samples a bin: one whole bin, then 5 samples
    idx = fd.minmax_indices(x, 4)
    assert idx.size <= 4 and 10 in idx
    rng = np.random.default_rng(4)
    for n, m in ((100_003, 10_000), (100_003, 9_999), (12_345, 7)):
        y = rng.normal(size=n)
        y[-1] = 60.0
        idx = fd.minmax_indices(y, m)
        assert idx.size <= m
        assert y[idx].max() == 60.0 and np.all(np.diff(idx) >= 0)


def test_thin_envelope_keeps_the_last_bins():
    """A trailing group of fewer than ``per`` bins is merged on its own, not dropped (the
    overview's and the recording's envelope ended before the run did)."""
    t = np.arange(10.0)
    lo, hi = np.zeros(10), np.zeros(10)
    lo[9], hi[9] = -3.0, 7.0  # per = 3: groups 0-2, 3-5, 6-8, then bin 9 alone
    tt, ll, hh = fd.thin_envelope(t, lo, hi, 4)
    assert tt.tolist() == [0.0, 3.0, 6.0, 9.0]
    assert ll[-1] == -3.0 and hh[-1] == 7.0 and ll.min() == -3.0 and hh.max() == 7.0
    lo[4] = np.nan  # a gap's NaN is ignored within its group
    assert fd.thin_envelope(t, lo, hi, 4)[1][1] == 0.0


def test_fit_results_are_shown(full_html):
    assert len(_table_rows(full_html, "fit-events")) == 1
    model = _table_rows(full_html, "model")
    assert len(model) == 2 and "0.46" in model[0]
    assert "Skipped: vertical: no bogie_frame vertical channel" in full_html
    assert "The identified model driven by the measured bogie frames" in full_html


def test_fit_curves_win_over_the_local_estimate(full_ctx):
    (tr,) = [t for t in fc.transmissibilities(full_ctx) if t.direction == "lateral"]
    assert tr.freqs_hz.size == 60 and tr.model_label == "fit model"
    np.testing.assert_allclose(tr.magnitude, 1.02 * tr.model_magnitude)


def test_measured_transmissibility_recovers_the_mount(bare_ctx):
    run = bare_ctx.run
    tr = fc.with_model(
        fc.measured_transmissibility(run["cb_lat"], run["conv_lat"], 0.2, 30.0),
        {"suspension_frequency_hz": 6.8, "damping_ratio": 0.1},
    )
    k = int(np.argmax(tr.magnitude))
    assert tr.freqs_hz[k] == pytest.approx(6.8 * np.sqrt(1 - 2 * 0.1**2), abs=0.3)
    above = tr.freqs_hz > 10
    assert np.median(tr.phase_deg[above]) < -90  # the equipment lags above resonance
    band = (tr.freqs_hz > 1.0) & (tr.freqs_hz < 12.0)
    np.testing.assert_allclose(tr.magnitude[band], tr.model_magnitude[band], rtol=0.2)


def _write_run_dir(root, name, rng, f_hz):
    run, _ = synthetic_run(rng)
    d = root / name
    d.mkdir(parents=True)
    write_table(quality_table(run), d / "quality.parquet")
    write_table(event_table(name), d / "events.parquet")
    fit = fit_dict(name)
    fit["equipment"][0]["suspension_frequency_hz"] = f_hz
    fit["equipment"][0]["within_design"] = f_hz < 7.0
    write_json_atomic(fit, d / "fit.json")
    write_json_atomic({"run": name, "status": "done", "stages": ["ingest"]}, d / "run.json")


def test_campaign_report_trend_and_links(tmp_path, rng):
    for name, f in (("day1", 6.6), ("day2", 6.9), ("day3", 7.2)):
        _write_run_dir(tmp_path, name, rng, f)
    (tmp_path / ".day4.partial-1").mkdir()  # a staging folder is not a run
    path = campaign_report.write_campaign_report(tmp_path, ["day2", "day1", "day3"])
    html = path.read_text(encoding="utf-8")
    _assert_self_contained(html)
    runs = _table_rows(html, "runs")
    assert [re.search(r"day\d", r).group(0) for r in runs] == ["day2", "day1", "day3"]
    assert '<a href="day1/report.html">' in html
    assert "Identified suspension frequency per equipment and run" in html
    assert len(_table_rows(html, "events")) == 3 * len(EPISODES)
    assert '<tr class="bad">' in html  # day3's converter is outside the range


def test_campaign_report_without_fits_says_not_computed(tmp_path):
    d = tmp_path / "r1"
    d.mkdir()
    (d / "run.json").write_text(json.dumps({"status": "done"}))
    html = campaign_report.build_campaign_report(tmp_path)
    assert f"Campaign trend: {builder.NOT_COMPUTED}" in html
