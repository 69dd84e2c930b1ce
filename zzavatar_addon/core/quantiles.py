"""np.percentile and np.median of one 1-D array, the same values without their wrappers' cost
(about 120 and 60 us a call against 15 to 30: the tracker calls them a dozen times a frame)."""

import numpy as np


def percentiles(values, qs):
    """np.percentile(values, qs) for a non-empty 1-D array and a few qs (the 'linear' method:
    the same formula, so the same floats)."""
    values = np.asarray(values)
    if values.dtype != np.float64:                     # numpy reckons in the array's own type
        return [float(v) for v in np.percentile(values, qs)]
    n = len(values)
    pos = [(n - 1) * (q / 100.0) for q in qs]
    low = [int(p // 1) for p in pos]
    kth = sorted({k for lo in low for k in (lo, min(lo + 1, n - 1))})
    part = np.partition(values, kth).tolist()
    out = []
    for p, lo in zip(pos, low):
        a, b, g = part[lo], part[min(lo + 1, n - 1)], p - lo
        diff = b - a
        out.append(b - diff * (1 - g) if g >= 0.5 else a + diff * g)
    return out


def median(values):
    """np.median(values) of a non-empty 1-D array, as a float."""
    n = len(values)
    half = n // 2
    if n % 2:
        return float(np.partition(values, half)[half])
    return float(np.partition(values, (half - 1, half))[half - 1:half + 1].mean())
