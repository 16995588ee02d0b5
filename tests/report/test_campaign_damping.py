"""The campaign report's damping-speed figure: the trend's line and band, the critical speed."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pipeline.outputs.builder import ReportBuilder
from pipeline.outputs.campaign_figures import damping_speed_figure
from pipeline.outputs.campaign_stability import add_damping
from pipeline.stability_table import speed_trends

SPEEDS = np.linspace(180.0, 300.0, 6)
SE = 0.005


def _rows() -> list[dict]:
    zeta = 0.15 * (330.0 - SPEEDS) / 150.0  # exactly linear: zero at 330 km/h
    return [
        {
            "channel": "bf1_lat",
            "status": "ok",
            "speed_kmh": float(v),
            "damping_ratio": float(z),
            "damping_se": SE,
            "damping_ratio_ci95_lo": float(z) - 2 * SE,
            "damping_ratio_ci95_hi": float(z) + 2 * SE,
        }
        for v, z in zip(SPEEDS, zeta, strict=True)
    ]


def _fieller_kmh(t: float) -> tuple[float, float]:
    """Fieller's 95 % interval of the zero of the exact line, from its closed form, km/h.

    With equal standard errors ``SE`` and no excess scatter the fitted line's
    variance at speed ``v`` is ``SE^2 (1/n + (v - mean)^2 / Sxx)``; the bounds
    are the roots of ``z(v)^2 = t^2`` times it.
    """
    n, vbar = SPEEDS.size, SPEEDS.mean()
    sxx = float(np.sum((SPEEDS - vbar) ** 2))
    a, b = 0.15 * 330.0 / 150.0, -0.15 / 150.0  # z(v) = a + b v
    k = (t * SE) ** 2
    # (a + b v)^2 - k (1/n + (v - vbar)^2 / sxx) = 0, a quadratic in v
    qa = b**2 - k / sxx
    qb = 2 * a * b + 2 * k * vbar / sxx
    qc = a**2 - k / n - k * vbar**2 / sxx
    r = np.sort(np.roots([qa, qb, qc]).real)
    return float(r[0]), float(r[1])


def test_trend_line_band_and_figure():
    tr = speed_trends(_rows(), 0.05)["bf1_lat"]
    assert tr.critical_speed_kmh == pytest.approx(330.0, abs=1e-6)
    z, lo, hi = tr.line(np.array([330.0, SPEEDS.mean()]))
    assert z[0] == pytest.approx(0.0, abs=1e-9)
    # at the mean speed the band is t * se / sqrt(n) (equal weights, no excess scatter)
    assert (hi[1] - lo[1]) / 2 == pytest.approx(tr.t_quantile * SE / math.sqrt(6), rel=1e-6)
    assert tr.t_quantile == pytest.approx(2.776, abs=1e-3)  # Student t, 4 degrees of freedom
    svg = damping_speed_figure(_rows(), {"bf1_lat": tr}, 0.05).to_svg()
    assert "330 km/h" in svg and "warning level 0.05" in svg and "bf1_lat" in svg


def test_no_stability_table_is_said(tmp_path):
    b = ReportBuilder("t", "s")
    add_damping(b, tmp_path)
    html = b.render()
    assert "Kinematic-mode damping against speed" in html
    assert "no steady span with a resolved kinematic mode and a speed" in html


def test_the_report_section_says_the_campaigns_critical_speed(monkeypatch, tmp_path):
    """The section drawn from a ``stability`` table: figure, and the margin in the caption."""
    from pipeline import tables
    from pipeline.outputs import campaign_stability

    rows = [{**r, "warning_damping_ratio": 0.05} for r in _rows()]
    table = tables.make_table("stability", rows)
    monkeypatch.setattr(campaign_stability, "campaign_table", lambda out, name: table)
    b = ReportBuilder("t", "s")
    add_damping(b, tmp_path)
    html = b.render()
    from scipy.stats import t

    lo, hi = _fieller_kmh(float(t.ppf(0.975, SPEEDS.size - 2)))  # 318-346
    assert f"bf1_lat: critical speed 330 km/h (95 % {lo:.0f}-{hi:.0f})" in html
    assert "no steady span" not in html
