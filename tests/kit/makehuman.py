"""The vendored MakeHuman body (sample_blends/makehuman, CC0): mesh, skeleton and weights, in
Blender's axes (Z up, metres), numpy only."""
from __future__ import annotations

import functools
import json
import lzma
from dataclasses import dataclass
from pathlib import Path

import numpy as np

DATA = Path(__file__).resolve().parents[2] / "sample_blends" / "makehuman"
BODY_VERTICES = 13380  # vertices 0-13379 are the body; the rest are helpers and joint cubes


@dataclass
class Body:
    verts: np.ndarray      # (n, 3) body vertices, Z up, metres
    quads: np.ndarray      # (f, 4) body faces
    uvs: np.ndarray        # (f, 4, 2) per face corner
    bones: dict            # name -> dict(head, tail, parent, roll)
    weights: dict          # bone -> (vertex indices, weights), body vertices only

    def chain_weight(self, names) -> np.ndarray:
        """Per body vertex, the sum of the weights of the bones `names`."""
        w = np.zeros(len(self.verts))
        for n in names:
            if n in self.weights:
                idx, val = self.weights[n]
                np.add.at(w, idx, val)
        return w

    def triangles(self, mask=None) -> np.ndarray:
        """The body's quads split into triangles; with a per-vertex mask, only the faces
        whose vertices are all in it."""
        q = self.quads if mask is None else self.quads[np.asarray(mask)[self.quads].all(axis=1)]
        return np.concatenate([q[:, [0, 1, 2]], q[:, [0, 2, 3]]])

    def heads_tails(self, names):
        return (np.array([self.bones[n]["head"] for n in names]),
                np.array([self.bones[n]["tail"] for n in names]))


def _read(name: str):
    with lzma.open(DATA / f"{name}.xz", "rt", encoding="utf-8") as f:
        return f.read()


@functools.lru_cache(maxsize=1)
def load() -> Body:
    verts_all, uv, faces, face_uv = [], [], [], []
    for line in _read("base.obj").splitlines():
        if line.startswith("v "):
            verts_all.append(line.split()[1:4])
        elif line.startswith("vt "):
            uv.append(line.split()[1:3])
        elif line.startswith("f "):
            corners = [c.split("/") for c in line.split()[1:]]
            faces.append([int(c[0]) - 1 for c in corners])
            face_uv.append([int(c[1]) - 1 if len(c) > 1 and c[1] else 0 for c in corners])
    v = np.array(verts_all, float)
    verts_all = np.stack([v[:, 0], -v[:, 2], v[:, 1]], axis=1) / 10.0  # decimetres, Y up
    uv = np.array(uv, float)
    body = [i for i, f in enumerate(faces) if len(f) == 4 and max(f) < BODY_VERTICES]
    quads = np.array([faces[i] for i in body], dtype=np.int64)
    uvs = uv[np.array([face_uv[i] for i in body])]
    groups = json.loads(_read("basemesh_vertex_groups.json"))
    rig = json.loads(_read("rig.default.json"))

    def place(end):
        if end["strategy"] == "CUBE":
            idx = np.concatenate([np.arange(a, b + 1) for a, b in groups[end["cube_name"]]])
            return verts_all[idx].mean(axis=0)
        if end["strategy"] == "VERTEX":
            return verts_all[end["vertex_index"]]
        return verts_all[end["vertex_indices"]].mean(axis=0)

    bones = {name: dict(head=place(b["head"]), tail=place(b["tail"]), parent=b.get("parent") or "",
                        roll=float(b.get("roll", 0.0)))
             for name, b in rig.items()}
    weights = {}
    for name, pairs in json.loads(_read("weights.default.json"))["weights"].items():
        a = np.array(pairs, float).reshape(-1, 2)
        keep = a[:, 0] < BODY_VERTICES
        weights[name] = (a[keep, 0].astype(np.int64), a[keep, 1])
    return Body(verts_all[:BODY_VERTICES], quads, uvs, bones, weights)


# chains of the left side, root to tip
ARM = ["upperarm01.L", "upperarm02.L", "lowerarm01.L", "lowerarm02.L"]
LEG = ["upperleg01.L", "upperleg02.L", "lowerleg01.L", "lowerleg02.L"]
FINGERS = [[f"finger{i}-{j}.L" for j in (1, 2, 3)] for i in range(1, 6)]


def turn_to_angle(parent_dir, child_dir, axis, degrees) -> float:
    """The turn (degrees) about the unit `axis` that leaves `child_dir` `degrees` from
    `parent_dir` (a joint bent at rest out of the plane it bends in is not at its rest angle
    plus the turn): bisection from the turn that brings the child nearest the parent's line
    (found by ternary search over -90..90) up to 180 degrees, where the angle grows with the
    turn (below that turn the angle grows again, the joint bending the other way)."""
    u, f, k = (np.asarray(v, float) for v in (parent_dir, child_dir, axis))
    u, f = u / np.linalg.norm(u), f / np.linalg.norm(f)

    def bent(t):
        c, s = np.cos(np.radians(t)), np.sin(np.radians(t))
        g = f * c + np.cross(k, f) * s + k * (k @ f) * (1.0 - c)  # Rodrigues
        return np.degrees(np.arccos(np.clip(u @ g, -1.0, 1.0)))
    lo, hi = -90.0, 90.0
    for _ in range(100):
        a, b = lo + (hi - lo) / 3.0, hi - (hi - lo) / 3.0
        lo, hi = (lo, b) if bent(a) < bent(b) else (a, hi)
    lo, hi = 0.5 * (lo + hi), 180.0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if bent(mid) < degrees else (lo, mid)
    return 0.5 * (lo + hi)


def _sliced(chain, subdivisions):
    """A limb of the body as Rings from Mesh slices it (24 rings of 32 points) under the Elbow
    formulation, bound with the panel's default material (D = 0.0916): its evaluator, its
    bones' heads and tails and their rest matrices."""
    from odeskin.core import Evaluator, Rig, slicing
    from tests.kit import limbs
    body = load()
    heads, tails = body.heads_tails(chain)
    res = slicing.rings_from_mesh(body.verts, body.triangles(body.chain_weight(chain) >= 0.5), heads, tails, 24, 32)
    mats = np.stack([limbs.bone_matrix(a, b) for a, b in zip(heads, tails)])
    return Evaluator(Rig(res.rings, heads, tails, mats, D_bind=0.0916, formulation="ELBOW"), subdivisions), heads, tails, mats


def sliced_leg(subdivisions: int = 2):
    """The left leg as sliced_arm slices the arm: its evaluator and knee(degrees), the pose
    with the knee bent that many degrees between its bones, backwards about the thigh crossed
    with the body's front-to-back axis.  Its chain has a twist joint inside the thigh."""
    from tests.kit import limbs
    ev, heads, tails, mats = _sliced(LEG, subdivisions)
    up, fore = tails[1] - heads[1], tails[2] - heads[2]
    axis = -np.cross(up / np.linalg.norm(up), [0.0, 1.0, 0.0])
    axis /= np.linalg.norm(axis)

    def knee(degrees):
        return limbs.bend_pose(mats, heads, [0.0, 0.0, np.radians(turn_to_angle(up, fore, axis, degrees)), 0.0], axis=axis)
    return ev, knee


def sliced_arm(subdivisions: int = 3):
    """The left arm as Rings from Mesh slices it (24 rings of 32 points) under the Elbow
    formulation, bound with the panel's default material (D = 0.0916): its evaluator and
    elbow(degrees), the pose with the elbow bent that many degrees between its bones."""
    from tests.kit import limbs
    ev, heads, tails, mats = _sliced(ARM, subdivisions)
    up, fore = tails[1] - heads[1], tails[2] - heads[2]
    rest = np.degrees(np.arccos(up @ fore / np.linalg.norm(up) / np.linalg.norm(fore)))

    def elbow(degrees):
        return limbs.bend_pose(mats, heads, [0.0, 0.0, np.radians(degrees - rest), 0.0], axis=np.cross(up, fore))
    return ev, elbow
