import numpy as np
import pytest

from tests.kit import metrics


def test_cylinder_volume_and_areas():
    M, r, h = 256, 0.3, 2.0
    ang = 2 * np.pi * np.arange(M) / M
    z = np.linspace(0, h, 11)
    grid = np.stack([np.broadcast_to(r * np.cos(ang), (11, M)), np.broadcast_to(r * np.sin(ang), (11, M)),
                     np.broadcast_to(z[:, None], (11, M))], axis=-1)
    exact_area = 0.5 * M * r * r * np.sin(2 * np.pi / M)  # polygon area
    assert np.allclose(metrics.ring_areas(grid), exact_area)
    assert abs(metrics.closed_volume(grid) - exact_area * h) < 1e-12
    # orientation-independent
    assert abs(metrics.closed_volume(grid[:, ::-1]) - exact_area * h) < 1e-12



def test_the_volume_between_two_planes_is_the_prism_they_cut_from_a_cylinder():
    """A polygonal cylinder cut by z <= 1 and a plane tilted across it: the prism between
    them, its base polygon's area times its mean height (the tilt's mean over the section is
    0), whichever way the grid runs; parallel planes, which meet nowhere, are refused."""
    M, n_rows = 256, 201
    ang = 2 * np.pi * np.arange(M) / M
    z = np.linspace(-5.0, 5.0, n_rows)
    grid = np.stack([np.broadcast_to(np.cos(ang), (n_rows, M)), np.broadcast_to(np.sin(ang), (n_rows, M)),
                     np.broadcast_to(z[:, None], (n_rows, M))], axis=-1)
    base = 0.5 * M * np.sin(2 * np.pi / M)
    tilt = np.array([0.0, 0.3, -1.0])
    L = np.linalg.norm(tilt)
    planes = [((0.0, 0.0, 1.0), 1.0), (tuple(tilt / L), 1.0)]  # z <= 1 and z >= 0.3 y - L
    for g in (grid, grid[:, ::-1], grid[::-1]):
        assert abs(metrics.volume_between_planes(g, planes) - base * (1.0 + L)) < 1e-10
    with pytest.raises(ValueError, match="parallel"):
        metrics.volume_between_planes(grid, planes[:1] + [((0.0, 0.0, -1.0), 2.0)])
