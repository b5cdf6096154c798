import numpy as np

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
