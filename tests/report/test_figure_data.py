"""The arrays the figures and the recording show: one kernel, one pairing rule, one model, one palette."""

from __future__ import annotations

import ast
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from model.identify import base_transmissibility
from model.roles import ROLES
from model.spectral import welch
from pipeline.analysis.spectra import Spectrum
from pipeline.analysis.stage import AnalysisResult
from pipeline.outputs import figure_data as fd
from pipeline.outputs import fit_curves as fc
from pipeline.outputs import recording
from pipeline.outputs.style import ROLE_COLORS, VIEWER_ROLE_COLORS, rgb
from pipeline.wide.lane import WideSpectrum


def _sine(a: float, f: float, fs: float, n: int) -> np.ndarray:
    return a * np.sin(2 * math.pi * f * np.arange(n) / fs)


@pytest.mark.parametrize("gap", [False, True])
def test_a_sine_of_amplitude_a_peaks_at_a(gap):
    x = _sine(2.5, 7.0, 500.0, 10_000)
    if gap:
        x[6000:6100] = np.nan  # the longest finite stretch is taken
    sp = fd.amplitude_spectrum(x, 500.0, 0.1, "x")
    k = int(np.argmax(sp.amplitude))
    assert sp.freqs_hz[k] == pytest.approx(7.0, abs=0.1)
    assert sp.amplitude[k] == pytest.approx(2.5, rel=0.02)


def test_too_short_a_stretch_has_no_spectrum():
    assert fd.amplitude_spectrum(np.full(100, np.nan), 500.0, 0.1) is None
    assert fd.amplitude_spectrum(np.ones(10), 500.0, 0.1) is None


def test_wide_spectrum_amplitude_peaks_at_a():
    est = welch(_sine(0.3, 49.0, 2000.0, 80_000), fs=2000.0, bin_width_hz=0.25)
    sp = fd.wide_amplitude_spectrum("x", WideSpectrum(est.freqs_hz, est.sxx, 10, 2000.0))
    assert sp.resolution_hz == pytest.approx(0.25)
    assert float(np.max(sp.amplitude)) == pytest.approx(0.3, rel=0.02)


def test_the_analysis_spectrum_is_read_by_channel_and_event(bare_ctx):
    f = np.linspace(0, 50, 501)
    psd = np.where(np.isclose(f, 7.6), 4.0, 1e-6)
    spec = Spectrum("cb_lat", 2, 10.0, 20.0, f, psd, 3, 0.5)
    result = AnalysisResult("r", (), None, (), {("cb_lat", 2): spec}, {}, ())
    got = fd.analysis_spectrum(result, "cb_lat", 2)
    assert got.amplitude.max() == pytest.approx(math.sqrt(2 * 4.0 * 1.5 * 0.5))
    assert fd.analysis_spectrum(result, "cb_lat", 1) is None
    assert fd.analysis_spectrum(None, "cb_lat", 2) is None
    ch = bare_ctx.run["cb_lat"]
    np.testing.assert_array_equal(
        fd.event_spectrum(result, ch, 2, 10.0, 20.0, 0.1).amplitude, got.amplitude
    )
    computed = fd.event_spectrum(result, ch, 1, 10.0, 20.0, 0.1)  # not kept: computed here
    assert computed is not None and computed.freqs_hz.size != f.size


def test_transmissibility_pairs_by_the_coupling_rule(bare_ctx):
    assert {t.direction for t in fc.transmissibilities(bare_ctx)} == {"lateral", "vertical"}
    run = bare_ctx.run
    loose = replace(run["cb_lat"], at_equipment=None)  # no longer at the converter's mounts
    wide = replace(bare_ctx.wide, run=run.with_channels(dict(run.channels, cb_lat=loose)))
    trs = fc.transmissibilities(replace(bare_ctx, wide=wide))
    assert [t.direction for t in trs] == ["vertical"]


def test_the_model_curve_is_the_identification_formula(bare_ctx):
    run = bare_ctx.run
    tr = fc.measured_transmissibility(run["cb_lat"], run["conv_lat"], 0.2, 30.0)
    tr = fc.with_model(tr, {"suspension_frequency_hz": 6.8, "damping_ratio": 0.1})
    h = base_transmissibility(tr.freqs_hz, 6.8, 0.1)
    np.testing.assert_allclose(tr.model_magnitude, np.abs(h))
    np.testing.assert_allclose(tr.model_phase_deg, np.degrees(np.angle(h)))
    assert tr.coherence.max() <= 1.0 + 1e-9
    # the 1-DOF closed form, independently: |T(fn)| = sqrt(1 + 4 zeta^2) / (2 zeta), and
    # the mass lags its base above resonance
    at = fc.with_model(tr, {"suspension_frequency_hz": 6.8, "damping_ratio": 0.1})
    k = int(np.argmin(np.abs(at.freqs_hz - 6.8)))
    r = at.freqs_hz[k] / 6.8
    closed = np.sqrt((1 + (0.2 * r) ** 2) / ((1 - r**2) ** 2 + (0.2 * r) ** 2))
    assert at.model_magnitude[k] == pytest.approx(closed, rel=1e-9)
    assert closed == pytest.approx(np.sqrt(1 + 0.04) / 0.2, rel=0.05)
    assert (at.model_phase_deg[at.freqs_hz > 2 * 6.8] < 0).all()


def test_every_role_has_one_colour_and_rgb_converts():
    assert set(ROLE_COLORS) == set(ROLES) == set(VIEWER_ROLE_COLORS)
    assert rgb("#d62728") == (214, 39, 40)


def test_the_recording_does_not_import_the_html_report():
    tree = ast.parse(Path(recording.__file__).read_text(encoding="utf-8"))
    names = {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)}
    names |= {
        f"{n.module}.{a.name}"
        for n in ast.walk(tree)
        if isinstance(n, ast.ImportFrom)
        for a in n.names
    }
    names |= {a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
    html = {
        "pipeline.outputs.run_report",
        "pipeline.outputs.campaign_report",
        "pipeline.outputs.builder",
    }
    assert not names & html
