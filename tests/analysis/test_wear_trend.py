"""The damping's trend with mileage: the wear slope and the critical speed at the latest mileage.

Known truth written here: per run, a damping estimate ``zeta = S (v_c(m) - v)``
with the critical speed ``v_c`` falling with mileage ``m`` (worn wheels, a
higher conicity), scattered by the estimate's own standard error (10 % of the
damping plus 0.003, the spread the ambient estimator gives on 5-min spans).
"""

from __future__ import annotations

import numpy as np

from pipeline.analysis.margin import mileage_trend, speed_trend

#: damping per km/h below the critical speed
S = 0.001
SPEEDS = np.linspace(180.0, 300.0, 5)
MILEAGES = np.array([0.0, 20000.0, 40000.0])


def v_crit(mileage_km: np.ndarray, per_km: float) -> np.ndarray:
    """The critical speed, km/h: 360 km/h new, falling ``per_km`` km/h per km of running."""
    return 360.0 - per_km * mileage_km


def campaign(seed: int, per_km: float):
    """Five speeds at each of three mileages: ``(v, m, zeta, se)`` and the true wear slope."""
    rng = np.random.default_rng(seed)
    v, m = (a.ravel() for a in np.meshgrid(SPEEDS, MILEAGES))
    zeta = S * (v_crit(m, per_km) - v)
    se = 0.1 * zeta + 0.003
    return v, m, zeta + se * rng.normal(size=zeta.size), se


def test_wear_slope_and_latest_critical_speed_cover_the_truth():
    per_km = 0.00125  # 360 -> 310 km/h over 40 000 km
    covered_slope = covered_crit = 0
    for seed in range(20):
        w = mileage_trend(*campaign(seed, per_km))
        assert w.reason is None, w.reason
        assert w.at_mileage_km == 40000.0
        truth_crit = float(v_crit(np.array(40000.0), per_km))
        assert abs(w.critical_speed_kmh / truth_crit - 1) < 0.07, (seed, w.critical_speed_kmh)
        lo, hi = w.critical_speed_ci95_kmh
        covered_crit += lo <= truth_crit <= hi
        slo, shi = w.damping_per_1000km_ci95
        covered_slope += slo <= -1000 * S * per_km <= shi  # -0.00125 per 1000 km
        assert w.significant
    assert covered_crit >= 18 and covered_slope >= 18, (covered_crit, covered_slope)


def test_speed_trend_alone_is_optimistic_for_the_latest_mileage():
    # the plain speed trend of the same wearing campaign reads a critical speed
    # between the new (360 km/h) and the latest mileage's (310 km/h): 323 km/h here
    v, m, z, se = campaign(3, 0.00125)
    plain = speed_trend(v, z, se, 0.05)
    assert 316.0 < plain.critical_speed_kmh < 360.0
    assert abs(mileage_trend(v, m, z, se).critical_speed_kmh - 310.0) < 5.0


def test_no_wear_is_not_significant():
    flat = sum(not mileage_trend(*campaign(100 + s, 0.0)).significant for s in range(20))
    assert flat >= 18


def test_one_mileage_gives_no_wear_trend():
    v, m, z, se = campaign(5, 0.00125)
    one = m == 20000.0
    w = mileage_trend(v[one], m[one], z[one], se[one])
    assert w.damping_per_1000km is None and w.critical_speed_kmh is None
    assert "1 mileage" in w.reason


def test_stability_rows_carry_the_channels_wear_trend():
    from pipeline.outputs.campaign_stability import _wear_said
    from pipeline.stability_table import _wear_flat, wear_trends

    v, m, z, se = campaign(3, 0.00125)
    keys = ("speed_kmh", "mileage_km", "damping_ratio", "damping_se")
    rows = [
        {"channel": ch, "status": "ok", **dict(zip(keys, vals, strict=True))}
        for ch in ("bf1_lat", "bf2_lat")
        for vals in zip(v, m, z, se if ch == "bf1_lat" else 2 * se, strict=True)
    ]
    rows.append({"channel": "bf1_lat", "status": "unresolved", **dict.fromkeys(keys)})
    trends = wear_trends(rows)
    assert trends["bf1_lat"] == mileage_trend(v, m, z, se)  # the unresolved row left out
    assert trends["bf2_lat"].critical_speed_ci95_kmh != trends["bf1_lat"].critical_speed_ci95_kmh
    flat = [{**r, **_wear_flat(trends[r["channel"]])} for r in rows]
    words = _wear_said(flat)
    crit = trends["bf1_lat"].critical_speed_kmh
    assert f"bf1_lat at 40000 km: critical speed {crit:.0f} km/h" in words
    assert "bf2_lat at 40000 km" in words
