"""drake_tactile/pad_wrench.py: what the pads can read of the object's wrench."""

import numpy as np
import pytest
from pydrake.systems.framework import DiagramBuilder

from drake_tactile.config import SceneConfig
from drake_tactile.pad_wrench import pad_contact_points, wrench_map, wrench_rank
from drake_tactile.scene import build_scene


@pytest.fixture(scope="module")
def pads():
    return build_scene(DiagramBuilder(), SceneConfig(task="ball")).pad_axes_G


def test_five_pads_on_a_sphere_read_the_force_and_no_moment(pads):
    W = wrench_map(pads, pad_contact_points(pads, 0.03))
    rank, s = wrench_rank(W)
    assert W.shape == (6, 5) and rank == 3
    np.testing.assert_allclose(W[3:], 0.0, atol=1e-15)  # r x n = -R n x n = 0 for every pad
    # the force rows are the pads' axes: N^T, of rank 3 (the cage holds in every direction)
    np.testing.assert_allclose(W[:3], pads.T)


def test_a_sixth_pad_on_the_sphere_adds_nothing_and_a_pad_off_the_centre_adds_a_moment(pads):
    sixth = np.vstack([pads, [0.0, 1.0, 0.0]])
    assert wrench_rank(wrench_map(sixth, pad_contact_points(sixth, 0.03)))[0] == 3
    # a pad pressing on a bar along G's +x, 0.06 m out, pushing along G's y: its moment
    # about G is r x n = 0.06 x e_y = 0.06 e_z
    bar_axes = np.vstack([pads, [0.0, 1.0, 0.0]])
    bar_points = np.vstack([pad_contact_points(pads, 0.03), [0.06, -0.004, 0.0]])
    W = wrench_map(bar_axes, bar_points)
    assert wrench_rank(W)[0] == 4
    np.testing.assert_allclose(W[3:, -1], [0.0, 0.0, 0.06])


def test_three_axis_pads_read_the_whole_wrench(pads):
    W = wrench_map(pads, pad_contact_points(pads, 0.03), tangential=True)
    assert W.shape == (6, 15) and wrench_rank(W)[0] == 6
