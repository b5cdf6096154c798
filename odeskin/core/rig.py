"""A bound rig: the rest skin on its bones, the rest force, a pose shape's differences, storage.

Binding solves the inverse problem (paper section 2): the nodal forces whose ODE curves pass
through the rest rings.  A force model with a pose shape (see forces.py) also inverts that
shape, brought into the bones' local frames, and keeps its differences from rest.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from . import beam, forces, patches, transforms as tf
from .errors import RigError
from .joints import FORMULATIONS, PROFILE, Joints


@dataclass
class Rig:
    rest_rings: np.ndarray      # (K, M, 3) rest skin, world space
    heads: np.ndarray           # (nb, 3) rest bone heads
    tails: np.ndarray           # (nb, 3) rest bone tails
    rest_pose: np.ndarray       # (nb, 4, 4) rest bone matrices M_r (world)
    D_bind: float               # flexural rigidity the force fields were computed with
    formulation: str = "JOINT_FRAME"
    blend_width: float = 1.0
    joint_reach: float = patches.JOINT_REACH  # ELBOW: key rings this many local radii either side of a joint
    profile_version: int = PROFILE  # blend profile version (see joints.profile())
    model: str = "LINEAR"       # an id of the force-model table (forces.py)
    limit: float = 0.0          # the model's Limit on theta / theta_s (0 = none)
    layout: patches.Layout = field(init=False, repr=False)
    joints: Joints = field(init=False, repr=False)
    key_pos: np.ndarray = field(init=False, repr=False)    # (nk, M, 3) key rings
    key_tan: np.ndarray = field(init=False, repr=False)    # (nk, M, 3) their tangents d/ds
    rest_force: np.ndarray = field(init=False, repr=False)  # (slots, M, 3) rest force P^r
    d_key_pos: np.ndarray = field(init=False, repr=False)  # pose shape minus rest, local
    d_key_tan: np.ndarray = field(init=False, repr=False)
    d_force: np.ndarray = field(init=False, repr=False)    # dP, in the bones' local frames
    joint_axis: np.ndarray = field(init=False, repr=False)   # (nb, 3) at the pose shape
    joint_theta: np.ndarray = field(init=False, repr=False)  # (nb,) theta_s per joint
    # the Several Poses model: the second and later pose shapes' differences (the first is in
    # d_key_pos, d_key_tan, d_force), and every shape's signed angle about joint_axis
    more: list = field(init=False, repr=False, default_factory=list)
    shape_theta: np.ndarray = field(init=False, repr=False, default=None)  # (S, nb)
    revision: int = field(init=False, default=0)  # counts set_pose_shape() calls (caches)

    # ------------------------------------------------------------------ bind
    def __post_init__(self):
        if self.formulation not in FORMULATIONS:
            raise RigError(f"unknown formulation {self.formulation!r}")
        forces.get(self.model)
        if not np.isfinite(self.D_bind) or self.D_bind <= 0:
            raise RigError("flexural rigidity must be positive")
        self.rest_rings = patches.check_rings(self.rest_rings)
        self.rest_pose = np.asarray(self.rest_pose, float).reshape(-1, 4, 4)
        self.layout = L = patches.plan(self.rest_rings, self.heads, self.tails,
                                       keys="JOINT" if self.formulation == "ELBOW" else "MID",
                                       reach=self.joint_reach)
        self.joints = Joints(L, self.rest_pose, self.blend_width, self.profile_version)
        self.key_pos = self.rest_rings[L.key_rings]
        self.key_tan = patches.tangents(self.rest_rings, L.s, L.key_rings)
        self.rest_force = self.invert(self.rest_rings[L.slot_ring], self.key_pos, self.key_tan)
        nb = len(self.rest_pose)
        self.d_key_pos = np.zeros_like(self.key_pos)
        self.d_key_tan = np.zeros_like(self.key_tan)
        self.d_force = np.zeros_like(self.rest_force)
        self.joint_axis = np.zeros((nb, 3))
        self.joint_theta = np.zeros(nb)

    @property
    def size(self) -> float:
        return float(np.ptp(self.rest_rings.reshape(-1, 3), axis=0).max())

    @property
    def force_model(self) -> forces.ForceModel:
        return forces.get(self.model)

    def invert(self, slot_pos, key_pos, key_tan) -> np.ndarray:
        """Nodal forces reproducing slot positions, patch by patch (the inverse problem)."""
        L = self.layout
        lengths = L.patch_length()
        F = np.zeros_like(slot_pos)
        for p, sl in enumerate(L.patch_slots):
            F[sl] = beam.rest_force(
                L.slot_u[sl], slot_pos[sl], key_pos[p], key_tan[p] * lengths[p],
                key_pos[p + 1], key_tan[p + 1] * lengths[p], self.D_bind)
        return F

    # ------------------------------------------------------------ pose shape
    def set_pose_shape(self, rings, pose, model: str, limit: float = 0.0) -> None:
        """The skin sculpted at a known pose: the final pose shape (interpolation) or the
        adjacent pose shape (extrapolation), or whatever `model`'s table entry asks for."""
        self.set_pose_shapes([(rings, pose)], model, limit)

    def _difference(self, fm, rings, pose):
        """A pose shape's differences from rest in the bones' local frames, and its joints'
        rotation axes and angles."""
        rings = patches.check_rings(rings)
        if rings.shape != self.rest_rings.shape:
            raise RigError(
                f"the {fm.pose_shape} pose shape has {rings.shape[0]} rings x {rings.shape[1]} "
                f"points, the rest shape {self.rest_rings.shape[0]} x {self.rest_rings.shape[1]}")
        L, J = self.layout, self.joints
        Mrel, rv = J.motion(pose)
        theta = np.linalg.norm(rv, axis=1)
        if theta.max() < forces.MIN_SHAPE_ANGLE:
            raise RigError(f"the {fm.pose_shape} pose does not bend any joint; pick the frame "
                           f"where the armature holds the {fm.pose_shape} pose")
        axis = np.where(theta[:, None] > forces.MIN_SHAPE_ANGLE,
                        rv / np.maximum(theta, 1e-300)[:, None], 0.0)
        Minv = np.linalg.inv(Mrel)
        B_s = rings[L.key_rings]
        T_s = patches.tangents(rings, L.s, L.key_rings)
        kb = L.key_bone
        B_loc = tf.apply(Minv[kb], B_s)
        T_loc = tf.rotate(Minv[kb, :3, :3], T_s)
        if self.formulation in ("PLAIN", "ELBOW"):
            F_s = self.invert(rings[L.slot_ring], B_s, T_s)
            F_loc = tf.rotate(np.linalg.inv(J.force_matrices(Mrel)), F_s)
        else:
            R, t = J.slot_frames(Mrel, rv)
            P_loc = tf.rotate(np.linalg.inv(R), rings[L.slot_ring] - t[:, None, :])
            F_loc = self.invert(P_loc, B_loc, T_loc)
        return (B_loc - self.key_pos, T_loc - self.key_tan, F_loc - self.rest_force), rv, axis, theta

    def set_pose_shapes(self, shapes, model: str, limit: float = 0.0) -> None:
        """Pose shapes [(rings, pose), ...] for `model`: one for a model with a pose shape,
        one or more for Several Poses (each exact at its pose)."""
        fm = forces.get(model)
        if not fm.pose_shape:
            raise RigError(f"the {fm.name.lower()} model uses no pose shape")
        if len(self.rest_pose) < 2:
            raise RigError(f"the {fm.name.lower()} model needs at least two bones")
        if not shapes:
            raise RigError(f"the {fm.name.lower()} model needs a {fm.pose_shape} pose shape")
        if len(shapes) > 1 and not fm.several:
            raise RigError(f"the {fm.name.lower()} model takes one pose shape, not {len(shapes)}")
        done = [self._difference(fm, rings, pose) for rings, pose in shapes]
        rvs = np.stack([d[1] for d in done])
        thetas = np.stack([d[3] for d in done])
        # one axis per joint: that of the pose that bends the joint most; each pose's angle
        # about it, signed
        most = np.argmax(thetas, axis=0)
        axis = np.stack([done[most[j]][2][j] for j in range(thetas.shape[1])])
        shape_theta = np.einsum("sji,ji->sj", rvs, axis)
        if fm.several:
            for j in range(thetas.shape[1]):
                a = shape_theta[:, j][np.abs(shape_theta[:, j]) >= forces.MIN_SHAPE_ANGLE]
                if len(np.unique(np.round(a, 6))) != len(a):
                    raise RigError(f"two pose shapes bend joint {j} by the same angle: "
                                   "give each pose a different bend")
        (self.d_key_pos, self.d_key_tan, self.d_force), _, _, _ = done[0]
        self.more = [d[0] for d in done[1:]]
        self.joint_axis = done[0][2] if not fm.several else axis
        self.joint_theta = done[0][3] if not fm.several else np.abs(shape_theta).max(axis=0)
        self.shape_theta = shape_theta if fm.several else None
        self.model = model
        self.limit = float(limit)
        self.revision += 1

    def differences(self):
        """The pose shapes' differences [(d_key_pos, d_key_tan, d_force), ...] ([] without)."""
        if not forces.get(self.model).pose_shape:
            return []
        return [(self.d_key_pos, self.d_key_tan, self.d_force)] + list(self.more)

    def shape_weights(self, rv: np.ndarray) -> np.ndarray:
        """Each pose shape's weight per joint (S, nb) for joint rotation vectors rv."""
        fm = forces.get(self.model)
        if not fm.pose_shape:
            return np.zeros((0, len(rv)))
        if not fm.several:
            return self.joint_ratios(rv)[None]
        angle = (rv * self.joint_axis).sum(axis=1)
        W = np.stack([forces.piecewise_weights(angle[j:j + 1], self.shape_theta[:, j], self.limit)[:, 0]
                      for j in range(len(rv))], axis=1)
        # a joint no pose bends follows the most bent one (as with one pose shape)
        bent = np.abs(self.shape_theta).max(axis=0) >= forces.MIN_SHAPE_ANGLE
        if bent.any():
            lead = int(np.argmax(np.abs(self.shape_theta).max(axis=0)))
            W[:, ~bent] = W[:, lead][:, None]
        return W

    def joint_ratios(self, rv: np.ndarray) -> np.ndarray:
        """The model's ratio per joint for joint rotation vectors rv (zero without a pose shape)."""
        fm = forces.get(self.model)
        if not fm.pose_shape:
            return np.zeros(len(rv))
        return fm.ratio(forces.signed_ratios(rv, self.joint_axis, self.joint_theta), self.limit)

    def spread(self, r: np.ndarray):
        """Per-patch and per-key-ring ratios from per-joint ones (a key ring shared by two
        patches takes the mean of theirs); linear in r."""
        L = self.layout
        pr = r[np.maximum(L.patch_joint, 0)]
        kr = np.empty(len(L.key_rings))
        kr[0], kr[-1] = pr[0], pr[-1]
        kr[1:-1] = 0.5 * (pr[:-1] + pr[1:])
        return pr, kr

    def ratios(self, rv: np.ndarray):
        """The model's ratio per patch and per key ring for the current joint rotations."""
        return self.spread(self.joint_ratios(rv))

    # ------------------------------------------------------------ storage
    def to_arrays(self) -> dict:
        K, M, _ = self.rest_rings.shape
        return {
            "shape": np.array([K, M, len(self.rest_pose)], dtype=np.int32),
            "rest_rings": self.rest_rings, "heads": np.asarray(self.heads, float),
            "tails": np.asarray(self.tails, float), "rest_pose": self.rest_pose,
            "D_bind": np.array([self.D_bind]), "blend_width": np.array([self.blend_width]),
            "joint_reach": np.array([self.joint_reach]),
            "profile": np.array([self.profile_version], dtype=np.int32),
            "limit": np.array([self.limit]),
            "formulation": np.array([FORMULATIONS.index(self.formulation)], dtype=np.int32),
            "model": np.array([forces.get(self.model).code], dtype=np.int32),
            "rest_force": self.rest_force, "key_tan": self.key_tan,
            "d_key_pos": self.d_key_pos, "d_key_tan": self.d_key_tan, "d_force": self.d_force,
            "joint_axis": self.joint_axis, "joint_theta": self.joint_theta,
            **({"more_d_key_pos": np.stack([m[0] for m in self.more]),
                "more_d_key_tan": np.stack([m[1] for m in self.more]),
                "more_d_force": np.stack([m[2] for m in self.more])} if self.more else {}),
            **({"shape_theta": self.shape_theta} if self.shape_theta is not None else {}),
        }

    @classmethod
    def from_arrays(cls, d: dict) -> "Rig":
        """Rebuild a bound rig from stored arrays (no inversion is redone for pose shapes)."""
        K, M, nb = (int(v) for v in np.asarray(d["shape"]).reshape(-1))
        rig = cls(
            rest_rings=np.asarray(d["rest_rings"], float).reshape(K, M, 3),
            heads=np.asarray(d["heads"], float).reshape(nb, 3),
            tails=np.asarray(d["tails"], float).reshape(nb, 3),
            rest_pose=np.asarray(d["rest_pose"], float).reshape(nb, 4, 4),
            D_bind=float(d["D_bind"][0]), formulation=FORMULATIONS[int(d["formulation"][0])],
            blend_width=float(d["blend_width"][0]),
            joint_reach=float(d["joint_reach"][0]) if "joint_reach" in d else 1.5,
            profile_version=int(d["profile"][0]) if "profile" in d else 0)
        rig.rest_force = np.asarray(d["rest_force"], float).reshape(rig.rest_force.shape)
        rig.key_tan = np.asarray(d["key_tan"], float).reshape(rig.key_tan.shape)
        rig.d_key_pos = np.asarray(d["d_key_pos"], float).reshape(rig.key_pos.shape)
        rig.d_key_tan = np.asarray(d["d_key_tan"], float).reshape(rig.key_tan.shape)
        rig.d_force = np.asarray(d["d_force"], float).reshape(rig.rest_force.shape)
        rig.joint_axis = np.asarray(d["joint_axis"], float).reshape(-1, 3)
        rig.joint_theta = np.asarray(d["joint_theta"], float).reshape(-1)
        rig.model = forces.by_code(int(d["model"][0])).id
        rig.limit = float(d["limit"][0])
        if "shape_theta" in d:
            rig.shape_theta = np.asarray(d["shape_theta"], float).reshape(-1, nb)
            n = len(rig.shape_theta) - 1
            if n:
                rig.more = list(zip(np.asarray(d["more_d_key_pos"], float).reshape((n,) + rig.key_pos.shape),
                                    np.asarray(d["more_d_key_tan"], float).reshape((n,) + rig.key_tan.shape),
                                    np.asarray(d["more_d_force"], float).reshape((n,) + rig.rest_force.shape)))
        rig.revision += 1
        return rig
