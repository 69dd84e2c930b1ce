"""core.quantiles gives numpy's percentiles and medians, float for float."""

import numpy as np
import pytest

from zzavatar_addon.core.quantiles import median, percentiles


@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_the_same_values_as_numpy(dtype):
    rng = np.random.default_rng(3)
    for trial in range(3000):
        n = int(rng.integers(1, 40)) if trial % 2 else int(rng.integers(1, 2500))
        a = (rng.normal(size=n) * 10 ** rng.uniform(-3, 3)).astype(dtype)
        if trial % 4 == 0:
            a = np.round(a, 1)                          # ties
        qs = [(1, 99), (3, 97), (2, 98), (5, 95), (99.5,), (0.1,)][trial % 6]
        assert percentiles(a, qs) == [float(v) for v in np.percentile(a, qs)]
        assert median(a) == float(np.median(a))


def test_a_single_value():
    assert percentiles(np.array([2.5]), (1, 99)) == [2.5, 2.5]
    assert median(np.array([2.5])) == 2.5
