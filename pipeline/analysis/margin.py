"""Stability margin from the kinematic mode's damping against speed: the critical speed.

Near the critical speed the kinematic mode's damping ratio falls about
linearly with speed, ``zeta(v) = a + b v`` (``docs/hunting.md`` §9.2
gives the method and its assumptions). From the estimates ``zeta_i +- se_i``
at speeds ``v_i``:

Fit
    Weighted least squares (weights ``1 / se_i^2``), about the weighted mean
    speed. The parameter covariance is scaled by ``max(1, chi2 / (n - 2))``:
    the scatter about the line widens the interval when it exceeds what the
    per-run errors say, never narrows it. Quantiles: Student t with ``n - 2``
    degrees of freedom.
Critical and warning speed
    Where the line reaches ``zeta = 0`` and ``zeta = warning_damping_ratio``:
    ``v_c = (c - a) / b``. The 95 % interval is Fieller's for that ratio, the
    speeds ``v`` with ``(a - c + b v)^2 <= t^2 var(a + b v)``. It is bounded
    exactly when the slope differs from zero at the same level; otherwise it is
    unbounded and no speed is given.
Wear (mileage)
    Where the estimates come from runs at two or more mileages (1 km apart),
    :func:`mileage_trend` fits ``zeta = a + b v + c m`` (``m`` the run's
    mileage, km) by the same weighted least squares: ``c`` is the change of
    damping with wear at constant speed, and the critical speed at the
    campaign's latest mileage ``m_L`` is Fieller's interval for the ``v``
    where ``a + c m_L + b v = 0``: the margin *now*, not averaged over the
    campaign's wear. A speed trend fitted without ``m`` to a wearing
    campaign reads the critical speed of a weighted mean of its mileages:
    optimistic for the latest.
No margin
    Fewer than :data:`MIN_SPEEDS` distinct speeds (1 km/h apart), speeds
    spanning under :data:`MIN_SPAN_KMH`, or a slope not significantly below
    zero (a flat or rising trend: Fieller's interval unbounded); the reason
    says which.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

#: distinct speeds (rounded to 1 km/h) a trend needs
MIN_SPEEDS = 3
#: the speeds' range a trend needs, km/h
MIN_SPAN_KMH = 20.0
#: distinct mileages (rounded to 1 km) a wear trend needs
MIN_MILEAGES = 2


@dataclass(frozen=True)
class SpeedTrend:
    """The damping-speed line and the speeds it implies (km/h; damping ratios of critical).

    ``slope_per_kmh`` and ``intercept`` (``zeta`` at 0 km/h) with their
    (scaled) standard errors; ``critical_speed_kmh`` / ``warning_speed_kmh``
    and their 95 % intervals ``(lo, hi)``; None with ``reason`` when the data
    do not support a margin. ``n_points``, ``n_speeds``: estimates and
    distinct speeds used.
    """

    n_points: int
    n_speeds: int
    reason: str | None = None
    slope_per_kmh: float | None = None
    slope_se: float | None = None
    intercept: float | None = None
    critical_speed_kmh: float | None = None
    critical_speed_ci95_kmh: tuple[float, float] | None = None
    warning_speed_kmh: float | None = None
    warning_speed_ci95_kmh: tuple[float, float] | None = None
    #: the line about ``mean_speed_kmh``: ``(var a, cov(a, b), var b)`` (scaled) and ``t``
    mean_speed_kmh: float | None = None
    covariance: tuple[float, float, float] | None = None
    t_quantile: float | None = None

    def line(self, speed_kmh: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The fitted damping at ``speed_kmh`` and its pointwise 95 % band ``(zeta, lo, hi)``."""
        if self.covariance is None or self.slope_per_kmh is None or self.intercept is None:
            nan = np.full(np.shape(speed_kmh), np.nan)
            return nan, nan, nan
        v = np.asarray(speed_kmh, dtype=float)
        u = v - float(self.mean_speed_kmh or 0.0)
        zeta = self.intercept + self.slope_per_kmh * v
        vaa, vab, vbb = self.covariance
        half = float(self.t_quantile or 0.0) * np.sqrt(vaa + 2 * u * vab + u * u * vbb)
        return zeta, zeta - half, zeta + half


def trend_fields(trend: SpeedTrend) -> dict[str, object]:
    """A :class:`SpeedTrend`'s speeds as JSON fields (intervals as ``[lo, hi]``)."""
    crit, warn = trend.critical_speed_ci95_kmh, trend.warning_speed_ci95_kmh
    return {
        "critical_speed_kmh": trend.critical_speed_kmh,
        "critical_speed_ci95_kmh": list(crit) if crit else None,
        "warning_speed_kmh": trend.warning_speed_kmh,
        "warning_speed_ci95_kmh": list(warn) if warn else None,
        "damping_slope_per_100kmh": 100 * trend.slope_per_kmh
        if trend.slope_per_kmh is not None
        else None,
        "margin_reason": trend.reason,
    }


def _t975(dof: int) -> float:
    from scipy import stats

    return float(stats.t.ppf(0.975, dof))


def fieller_interval(
    a: float, b: float, cov: np.ndarray, level: float, t: float
) -> tuple[float, float] | None:
    """Fieller's interval for the ``v`` where ``a + b v = level``; None when unbounded.

    ``cov``: the 2x2 covariance of ``(a, b)``; ``t``: the quantile. The set of
    ``v`` with ``(a - level + b v)^2 <= t^2 (c_aa + 2 v c_ab + v^2 c_bb)`` is a
    bounded interval only when ``b^2 > t^2 c_bb``.
    """
    a0 = a - level
    qa = b * b - t * t * cov[1, 1]
    qb = 2 * (a0 * b - t * t * cov[0, 1])
    qc = a0 * a0 - t * t * cov[0, 0]
    disc = qb * qb - 4 * qa * qc
    if qa <= 0 or disc < 0:
        return None
    root = math.sqrt(disc)
    return ((-qb - root) / (2 * qa), (-qb + root) / (2 * qa))


def _weighted_lsq(x: np.ndarray, z: np.ndarray, se: np.ndarray):
    """``(coef, cov, dof)`` of ``z ~ x @ coef``, weights ``1 / se^2``, cov scaled by ``max(1, chi2/dof)``."""
    w = 1.0 / se**2
    xtw = x.T * w
    cov = np.linalg.pinv(xtw @ x)
    coef = cov @ (xtw @ z)
    dof = z.size - x.shape[1]
    chi2 = float(np.sum(w * (z - x @ coef) ** 2))
    return coef, cov * max(1.0, chi2 / dof if dof > 0 else 1.0), dof


def _wmean(a: np.ndarray, se: np.ndarray) -> float:
    return float(np.sum(a / se**2) / np.sum(1.0 / se**2))


def _weighted_line(v: np.ndarray, z: np.ndarray, se: np.ndarray):
    """``(a, b, cov, vbar, dof)`` of the weighted line about the mean speed (scaled covariance)."""
    vbar = _wmean(v, se)
    coef, cov, dof = _weighted_lsq(np.column_stack([np.ones_like(v), v - vbar]), z, se)
    return float(coef[0]), float(coef[1]), cov, vbar, dof


def speed_trend(
    speed_kmh: np.ndarray, damping: np.ndarray, damping_se: np.ndarray, warning_ratio: float
) -> SpeedTrend:
    """The damping-speed line of the estimates and the critical and warning speeds.

    Parameters
    ----------
    speed_kmh, damping, damping_se : numpy.ndarray
        Per estimate: speed (km/h), damping ratio and its standard error;
        non-finite or non-positive errors are left out.
    warning_ratio : float
        ``[analysis.hunting] warning_damping_ratio``.
    """
    v, z, se = (np.asarray(a, dtype=float) for a in (speed_kmh, damping, damping_se))
    ok = np.isfinite(v) & np.isfinite(z) & np.isfinite(se) & (se > 0)
    v, z, se = v[ok], z[ok], se[ok]
    n_speeds = int(np.unique(np.round(v)).size)
    base = {"n_points": int(v.size), "n_speeds": n_speeds}
    if n_speeds < MIN_SPEEDS:
        return SpeedTrend(**base, reason=f"too few speeds: {n_speeds} (at least {MIN_SPEEDS})")
    span = float(v.max() - v.min())
    if span < MIN_SPAN_KMH:
        return SpeedTrend(
            **base, reason=f"speeds span {span:.3g} km/h, under {MIN_SPAN_KMH:g} km/h"
        )
    a_c, b, cov, vbar, dof = _weighted_line(v, z, se)
    t = _t975(max(dof, 1))
    fit = {
        "slope_per_kmh": b,
        "slope_se": math.sqrt(cov[1, 1]),
        "intercept": a_c - b * vbar,
        "mean_speed_kmh": vbar,
        "covariance": (float(cov[0, 0]), float(cov[0, 1]), float(cov[1, 1])),
        "t_quantile": t,
    }
    crit = fieller_interval(a_c, b, cov, 0.0, t)
    if b >= 0 or crit is None:
        why = (
            f"no significant fall of damping with speed (slope {100 * b:.3g} +- "
            f"{100 * t * math.sqrt(cov[1, 1]):.3g} per 100 km/h): the critical speed's "
            "interval is unbounded"
        )
        return SpeedTrend(**base, **fit, reason=why)
    warn = fieller_interval(a_c, b, cov, warning_ratio, t)
    return SpeedTrend(
        **base,
        **fit,
        critical_speed_kmh=vbar - a_c / b,
        critical_speed_ci95_kmh=(crit[0] + vbar, crit[1] + vbar),
        warning_speed_kmh=vbar + (warning_ratio - a_c) / b,
        warning_speed_ci95_kmh=(warn[0] + vbar, warn[1] + vbar) if warn else None,
    )


@dataclass(frozen=True)
class WearTrend:
    """The damping's change with mileage at constant speed, and the critical speed at the latest.

    ``damping_per_1000km`` with its 95 % interval (``(lo, hi)``);
    ``significant``: the interval excludes zero. ``at_mileage_km``: the
    campaign's latest mileage, where ``critical_speed_kmh`` (and its Fieller
    95 % interval) is evaluated. ``reason`` says why there is no wear trend
    (everything None) or, with a trend, why no critical speed.
    """

    n_points: int
    n_mileages: int
    reason: str | None = None
    damping_per_1000km: float | None = None
    damping_per_1000km_ci95: tuple[float, float] | None = None
    significant: bool | None = None
    at_mileage_km: float | None = None
    critical_speed_kmh: float | None = None
    critical_speed_ci95_kmh: tuple[float, float] | None = None


def _weighted_plane(v: np.ndarray, m: np.ndarray, z: np.ndarray, se: np.ndarray):
    """``(coef, cov, vbar, mbar, dof)`` of ``zeta = a + b (v - vbar) + c (m - mbar)`` (scaled)."""
    vbar, mbar = _wmean(v, se), _wmean(m, se)
    x = np.column_stack([np.ones_like(v), v - vbar, m - mbar])
    coef, cov, dof = _weighted_lsq(x, z, se)
    return coef, cov, vbar, mbar, dof


def mileage_trend(
    speed_kmh: np.ndarray,
    mileage_km: np.ndarray,
    damping: np.ndarray,
    damping_se: np.ndarray,
) -> WearTrend:
    """Damping against speed and mileage: the wear slope and the critical speed at the latest mileage.

    Parameters
    ----------
    speed_kmh, mileage_km, damping, damping_se : numpy.ndarray
        Per estimate: speed (km/h), the run's mileage (km), damping ratio and
        its standard error; an estimate missing any of them is left out.
    """
    arrays = (speed_kmh, mileage_km, damping, damping_se)
    v, m, z, se = (np.asarray(a, dtype=float) for a in arrays)
    ok = np.isfinite(v) & np.isfinite(m) & np.isfinite(z) & np.isfinite(se) & (se > 0)
    v, m, z, se = v[ok], m[ok], z[ok], se[ok]
    n_m = int(np.unique(np.round(m)).size)
    base = {"n_points": int(v.size), "n_mileages": n_m}
    if n_m < MIN_MILEAGES:
        return WearTrend(**base, reason=f"runs at {n_m} mileage(s) (at least {MIN_MILEAGES})")
    n_speeds = int(np.unique(np.round(v)).size)
    if n_speeds < MIN_SPEEDS or v.size < 4:
        why = f"{v.size} estimates at {n_speeds} speeds: too few to separate speed and wear"
        return WearTrend(**base, reason=why)
    coef, cov, vbar, mbar, dof = _weighted_plane(v, m, z, se)
    t = _t975(max(dof, 1))
    c, c_se = float(coef[2]), math.sqrt(max(float(cov[2, 2]), 0.0))
    wear = {
        "damping_per_1000km": 1000 * c,
        "damping_per_1000km_ci95": (1000 * (c - t * c_se), 1000 * (c + t * c_se)),
        "significant": abs(c) > t * c_se,
        "at_mileage_km": float(m.max()),
    }
    # the damping at the latest mileage and mean speed, a_L, and its covariance with b
    d = wear["at_mileage_km"] - mbar
    a_l = float(coef[0] + c * d)
    var_a = float(cov[0, 0] + 2 * d * cov[0, 2] + d * d * cov[2, 2])
    cov_ab = float(cov[0, 1] + d * cov[1, 2])
    b = float(coef[1])
    crit = fieller_interval(a_l, b, np.array([[var_a, cov_ab], [cov_ab, cov[1, 1]]]), 0.0, t)
    if b >= 0 or crit is None:
        why = "no significant fall of damping with speed at the latest mileage: unbounded"
        return WearTrend(**base, **wear, reason=why)
    return WearTrend(
        **base,
        **wear,
        critical_speed_kmh=vbar - a_l / b,
        critical_speed_ci95_kmh=(crit[0] + vbar, crit[1] + vbar),
    )
