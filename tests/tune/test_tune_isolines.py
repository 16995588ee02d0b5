"""The tuning map's iso-lines (marching squares) against fields with known level sets."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.outputs.tune_figure import ISO_LEVELS, iso_lines, tune_figure


def test_iso_line_of_a_field_linear_in_log_axes_lies_on_the_level_set() -> None:
    # v = ln f + 2 ln z on geometric axes: linear along each cell edge, so every crossing is exact
    f, z = np.geomspace(4.0, 12.0, 9), np.geomspace(0.01, 0.3, 7)
    v = np.log(f)[None, :] + 2.0 * np.log(z)[:, None]
    level = np.log(7.0) + 2.0 * np.log(0.05)
    x, y = iso_lines(f, z, v, level)
    ok = np.isfinite(x)
    assert ok.sum() >= 2 * 5  # several cells crossed
    assert np.log(x[ok]) + 2.0 * np.log(y[ok]) == pytest.approx(level, abs=1e-12)
    # the level set z = 0.05 sqrt(7 / f) runs across the whole frequency range of the grid
    assert x[ok].min() == pytest.approx(4.0, rel=1e-9) and x[ok].max() > 10.0


def test_saddle_pairs_by_the_cell_mean() -> None:
    # high corners (0, 0) and (1, 1), mean 0.55 > 0.5: the high ones connect, the low corners
    # (x=1, y=-1) and (x=0, y=1) are cut off, one segment each
    x, y = iso_lines(np.array([0.0, 1.0]), np.array([-1.0, 1.0]), [[1.0, 0.0], [0.0, 1.2]], 0.5)
    segs = {
        tuple(sorted(zip(x[k : k + 2].round(6), y[k : k + 2].round(6), strict=True)))
        for k in (0, 3)
    }
    # the crossings by hand: bottom x = 0.5, right y = -1 + 2 (0.5 / 1.2), top x = 0.5 / 1.2,
    # left y = 0
    right, top = round(-1 + 1 / 1.2, 6), round(0.5 / 1.2, 6)
    assert segs == {((0.5, -1.0), (1.0, right)), ((0.0, 0.0), (top, 1.0))}


def bowl(f: np.ndarray, z: np.ndarray) -> np.ndarray:
    """A floor rms with its minimum 0.1 m/s^2 at 7 Hz, 5 %."""
    return 0.1 * (1 + np.log(f / 7.0) ** 2 + 0.1 * np.log(z / 0.05) ** 2)


def test_the_map_draws_one_iso_line_per_level_within_its_range() -> None:
    f, z = np.geomspace(4.0, 12.0, 33), np.geomspace(0.01, 0.3, 12)  # the search grid's size
    rms = bowl(f[None, :], z[:, None])
    entry = {
        "equipment": "box",
        "direction": "lateral",
        "type": "B",
        "contour": {"frequency_hz": f, "damping_ratio": z, "floor_weighted_rms_ms2": rms},
    }
    ax = tune_figure([entry]).axes[0]
    lines = [s for s in ax.series if s.kind == "line" and s.style.get("gid") == "isoline"]
    assert len(lines) == len(ISO_LEVELS)
    lo = rms.min()
    for s, frac in zip(lines, ISO_LEVELS, strict=True):
        ok = np.isfinite(s.x)
        # on the bowl the crossings lie within a cell's interpolation error (< 0.3 %) of the level
        assert bowl(s.x[ok], s.y[ok]) == pytest.approx(lo * (1 + frac), rel=0.003)
