"""What the tests of shared trial work compare: rows column by column, and the camera faults they switch on."""

import math

# Every camera fault at once: frame drops in bursts, outliers, latency and its spikes.
CAMERA_FAULTS = {"vision.frame_drop_probability": 0.1, "vision.frame_drop_mean_burst": 3.0,
                 "vision.outlier_probability": 0.03, "vision.latency_ms": 3, "vision.latency_spike_probability": 0.01}


def same_row(a: dict, b: dict) -> bool:
    """Equal column by column, NaN equal to NaN."""
    def same(x, y):
        return x == y or (isinstance(x, float) and isinstance(y, float) and math.isnan(x) and math.isnan(y))
    return a.keys() == b.keys() and all(same(a[k], b[k]) for k in a)
