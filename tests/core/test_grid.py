"""The output mesh grid: a closed tube of quads (with caps, a closed surface), facing outwards,
with UVs along and around the limb."""
import numpy as np
import pytest

from odeskin.core import grid
from tests.kit import limbs


def _faces(loops, starts, totals):
    return [tuple(loops[s:s + t]) for s, t in zip(starts, totals)]


def _edges(faces):
    count = {}
    for f in faces:
        for a, b in zip(f, f[1:] + f[:1]):
            count[(a, b)] = count.get((a, b), 0) + 1
    return count


def _signed_volume(points, faces):
    vol = 0.0
    for f in faces:
        p0 = points[f[0]]
        for a, b in zip(f[1:-1], f[2:]):
            vol += np.dot(p0, np.cross(points[a], points[b])) / 6.0
    return vol


@pytest.mark.parametrize("reverse_rings", [False, True])
@pytest.mark.parametrize("caps", [False, True])
def test_grid_is_a_tube_of_quads_facing_outwards(caps, reverse_rings):
    rings, *_ = limbs.tube([1.0, 1.0], n_rings=9, n_points=7, radius=0.2, bulge=0.2)
    if reverse_rings:
        rings = rings[:, ::-1]  # points around each ring the other way
    n_rows, M = rings.shape[:2]
    flip = grid.outward_flip(rings)
    assert flip == reverse_rings
    loops, starts, totals = grid.topology(n_rows, M, caps, flip)
    faces = _faces(loops, starts, totals)
    assert len(faces) == (n_rows - 1) * M + (2 if caps else 0)
    assert all(len(f) == 4 for f in faces[:(n_rows - 1) * M])
    assert sorted(set(loops)) == list(range(n_rows * M))
    edges = _edges(faces)
    # every directed edge once: consistently oriented; each edge has its twin except the
    # open ends of a tube without caps
    assert max(edges.values()) == 1
    unpaired = [e for e in edges if (e[1], e[0]) not in edges]
    assert len(unpaired) == (0 if caps else 2 * M)
    points = rings.reshape(-1, 3)
    if caps:
        assert _signed_volume(points, faces) > 0  # closed, normals outwards
    else:  # each quad's normal points away from the limb's axis
        for f in faces:
            p = points[list(f)]
            n = np.cross(p[1] - p[0], p[2] - p[0])
            c = p.mean(axis=0)
            assert np.dot(n, c[:2].tolist() + [0.0]) > 0


@pytest.mark.parametrize("caps", [False, True])
def test_uvs_run_along_and_around_the_limb(caps):
    n_rows, M = 6, 5
    row_s = np.array([0.0, 0.1, 0.3, 0.6, 0.8, 1.0])
    loops, starts, totals = grid.topology(n_rows, M, caps, False)
    uvs = grid.uvs(row_s, M, caps, False)
    assert uvs.shape == (len(loops), 2) and uvs.dtype == np.float32
    for f, (s, t) in enumerate(zip(starts, totals)):
        vs = loops[s:s + t]
        uv = uvs[s:s + t]
        if t == 4:  # a quad: u is its vertex's row parameter, v its place around the ring
            assert np.allclose(uv[:, 0], row_s[vs // M])
            around = vs % M
            seam = (around == 0) & np.any(around == M - 1)  # the quad that closes the ring
            assert np.allclose(uv[:, 1], np.where(seam, 1.0, around / M))
        else:  # a cap keeps its ring's u
            assert np.allclose(uv[:, 0], row_s[0] if vs[0] < M else row_s[-1])
    flipped = grid.uvs(row_s, M, caps, True)
    loops_f, starts_f, totals_f = grid.topology(n_rows, M, caps, True)
    # flipping reverses each face's loops, and its UVs with them
    for s, t in zip(starts, totals):
        assert np.array_equal(loops_f[s:s + t], loops[s:s + t][::-1])
        assert np.allclose(flipped[s:s + t], uvs[s:s + t][::-1])
