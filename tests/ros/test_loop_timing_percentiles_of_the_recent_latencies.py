"""loop_timing: latencies paired state by state, and the diagnostics' percentiles of the recent ones."""
import numpy as np
import pytest

from delta_ros.loop_timing import LoopAccounting


def _feed(acc, latencies):
    """State k published at k ms, its command (values unique per k) received ``latencies[k]`` later."""
    for k, lat in enumerate(latencies):
        wall = k * 1e-3
        acc.state_published(k, wall)
        values = (float(k), 0.0, 0.0)
        acc.command_received(values, wall + lat)
        acc.command_identified(values, k)


@pytest.mark.parametrize("n", [1, 7, 50, 137])
def test_recent_percentiles_equal_numpy_over_the_last_latencies(n):
    lat = np.random.default_rng(n).uniform(1e-4, 9e-4, n)
    acc = LoopAccounting(recent=50)
    assert acc.recent_percentiles((50, 99)) is None
    _feed(acc, lat)
    np.testing.assert_allclose(acc.latencies_s, lat, rtol=0, atol=1e-15)
    qs = (0, 50, 90, 99, 100)
    np.testing.assert_allclose(acc.recent_percentiles(qs), np.percentile(lat[-50:], qs), rtol=0, atol=1e-15)
