"""The report's interval figure: per-event estimates with their intervals beside the whole-run one."""

from __future__ import annotations

from matplotlib.patches import Rectangle

from pipeline.outputs.fit_scatter import interval_figure


def _row(events):
    return {
        "name": "converter",
        "direction": "lateral",
        "suspension_frequency_hz": 6.8,
        "suspension_frequency_ci95_hz": [6.7, 6.9],
        "damping_ratio": 0.08,
        "damping_ratio_ci95": [None, None],  # open: no band drawn
        "events": events,
    }


def test_each_event_is_drawn_with_its_interval_beside_the_whole_run_band():
    events = [
        {"event": 1, "t_start_s": 10.0, "t_end_s": 20.0, "suspension_frequency_hz": 6.75,
         "suspension_frequency_ci95_hz": [6.6, 6.9], "damping_ratio": 0.09,
         "damping_ratio_ci95": [0.07, 0.11]},
        {"event": 2, "t_start_s": 40.0, "t_end_s": 50.0, "suspension_frequency_hz": None,
         "suspension_frequency_ci95_hz": [None, None], "damping_ratio": None,
         "damping_ratio_ci95": [None, None]},
    ]  # fmt: skip
    fig = interval_figure([_row(events), _row([])])
    (f_ax, z_ax) = fig.axes  # the row without events gets no column
    f_bar = f_ax.containers[0]
    ((x, y),) = f_bar.lines[0].get_xydata()  # one point: event 2 has no estimate
    assert (x, y) == (15.0, 6.75) and len(f_ax.containers) == 1
    (seg,) = f_bar.lines[2][0].get_segments()
    assert seg[0][1] == 6.6 and seg[1][1] == 6.9  # the event's own interval
    bands = [p for p in f_ax.patches if isinstance(p, Rectangle)]
    assert any(abs(p.get_y() - 6.7) < 1e-12 and abs(p.get_height() - 0.2) < 1e-9 for p in bands)
    assert not [p for p in z_ax.patches if isinstance(p, Rectangle)]  # open interval: no band


def test_no_events_no_figure():
    assert interval_figure([_row([])]) is None
