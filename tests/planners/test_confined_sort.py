"""The sweep's event sort (a heapsort, so a cold start compiles no generic quicksort) orders
as ``np.sort`` does, NaN last."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from planners.confined import _sorted


@settings(max_examples=200, deadline=None)
@given(arrays(np.float64, st.integers(0, 60),
              elements=st.floats(-2.0, 2.0) | st.just(float("nan")) | st.sampled_from([0.0, 1.0])))
def test_sorted_equals_np_sort(x: np.ndarray) -> None:
    assert np.array_equal(_sorted(x), np.sort(x), equal_nan=True)
