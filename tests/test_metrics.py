"""Trial metrics and success rules on hand-made traces."""

import numpy as np

from coiler.metrics import e_p_m2, judge, shape_error_m


def test_shape_error_and_e_p():
    target = np.zeros((13, 2))
    pos = np.zeros((13, 3))
    pos[:, 0] = 0.03
    pos[:, 1] = 0.04
    assert np.isclose(shape_error_m(pos, target), 0.05)
    assert np.isclose(e_p_m2(pos, target), 13 * 0.0025)


def test_success_needs_the_tolerance_held():
    t = np.arange(0, 10, 0.1)
    err = np.where(t < 4.0, 0.05, 0.005)
    out = judge(t, err, 0.01, 1.0, 30.0, faulted=False)
    assert out.success and np.isclose(out.task_time_s, 4.0) and np.isclose(out.task_error_m, 0.005)
    flicker = np.where((t > 4.0) & ((np.round(t * 10) % 5) == 0), 0.02, err)  # breaks every 0.5 s
    assert not judge(t, flicker, 0.01, 1.0, 30.0, faulted=False).success
    late = judge(t, err, 0.01, 1.0, 3.0, faulted=False)
    assert not late.success
    assert not judge(t, err, 0.01, 1.0, 30.0, faulted=True, fault_reason="overstretch").success
