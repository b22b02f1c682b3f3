"""The Ipopt transcription's local back-off: how much an interval over its limits gives up
(issue 13, fourth round)."""

import numpy as np
import pytest

from spctom_casadi.solvers.transcription import _local_margins

TOL = 1e-3


def test_an_interval_over_backs_off_by_its_excess_and_so_do_its_neighbours():
    ratios = np.full(10, 0.99)
    ratios[4] = 1.012  # 1.2 % over between its check points
    ratios[8] = 1.0009  # within the tolerance: left alone
    local = _local_margins(np.zeros(10), 0.0, ratios, TOL)
    # the certificate's rule for one plan over by 1.2 % (certify.backed_off, written out):
    # its range shrunk by the excess, and a quarter of the tolerance more; not twice it
    # (a re-solve's iterations grow with the margin; the motion gives up only what it must)
    expected = 1 - 1 / 1.012 * (1 - TOL / 4)
    assert local[3:6] == pytest.approx([expected] * 3, rel=1e-12)
    assert np.all(local[[0, 1, 2, 6, 7, 8, 9]] == 0.0)


def test_margins_grow_from_the_last_round_and_over_a_uniform_margin():
    ratios = np.ones(6)
    ratios[2] = 1.005
    first = np.array([0.0, 0.0, 0.01, 0.0, 0.0, 0.0])
    local = _local_margins(first, 0.002, ratios, TOL)
    # the plan rode 1 - (0.002 + 0.01) on interval 2 and still broke it by 0.5 %: the next
    # range is that one shrunk by the excess (in total margin), the uniform part kept apart
    total = 1 - (1 - 0.012) / 1.005 * (1 - TOL / 4)
    assert local[2] == pytest.approx(total - 0.002, rel=1e-12)
    assert local[1] == pytest.approx(1 - (1 - 0.002) / 1.005 * (1 - TOL / 4) - 0.002, rel=1e-12)
    assert local[0] == 0.0 and local[4] == 0.0
