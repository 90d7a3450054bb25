"""The recording plot stays cheap whatever the recording: downsampled to the pixels it
fills, a bounded number of panels, and every event of a label drawn as one collection."""

import numpy as np
from matplotlib.collections import LineCollection

from core.plots import recording_figure


def test_a_wide_long_recording_with_thousands_of_events_draws_a_bounded_figure():
    rng = np.random.default_rng(0)
    data = rng.normal(size=(50_000, 300))
    data[31_337, 0] = 40.0  # a one-sample spike survives the downsampling (min/max buckets)
    events = [("snap", i) for i in range(0, 50_000, 10)] + [("slide", 7)]
    channels = [f"c{k}" for k in range(300)]
    fig = recording_figure(data, channels, 250.0, events, "big", max_points=2000,
                           max_channels=24)
    axes = fig.axes
    assert len(axes) == 24
    assert "first 24 of 300 channels" in fig.get_suptitle()
    for ax in axes:
        (line,) = ax.get_lines()
        assert len(line.get_xdata()) <= 2000
        collections = [c for c in ax.collections if isinstance(c, LineCollection)]
        assert len(collections) == 2  # one per label, not one artist per event
        assert sum(len(c.get_segments()) for c in collections) == len(events)
    assert axes[0].get_lines()[0].get_ydata().max() == 40.0


def test_a_short_recording_is_drawn_sample_for_sample():
    data = np.arange(300.0).reshape(100, 3)
    fig = recording_figure(data, ["Fx", "Fy", "Fz"], 250.0, [("snap", 50)])
    assert len(fig.axes) == 3 and not fig.get_suptitle()
    np.testing.assert_array_equal(fig.axes[2].get_lines()[0].get_ydata(), data[:, 2])
