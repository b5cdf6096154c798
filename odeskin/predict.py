"""The pose of a rig driven only by its action's F-Curves, computed before Blender evaluates the
frame, so a skin can be written within the frame's one evaluation.

Blender decides a pose from many things (drivers, constraints, IK, the NLA, parents); this
module only predicts the rigs where none of them play a part, says why when it cannot, and
the frame handler checks every prediction against the evaluated pose afterwards.
"""
from __future__ import annotations

import mathutils
import numpy as np

from .adapter import matrices_to_array

_ROTATION = {"QUATERNION": "rotation_quaternion", "AXIS_ANGLE": "rotation_axis_angle"}
_SIZES = {"location": 3, "rotation_quaternion": 4, "rotation_euler": 3, "rotation_axis_angle": 4,
          "scale": 3}


def _fcurves(anim):
    """The F-Curves of an animation data's action (its slot's channelbag on Blender 4.4+)."""
    act = anim.action
    if act is None:
        return ()
    slot = getattr(anim, "action_slot", None)
    if hasattr(act, "layers") and slot is not None:
        from bpy_extras import anim_utils
        bag = anim_utils.action_get_channelbag_for_slot(act, slot)
        return tuple(bag.fcurves) if bag is not None else ()
    return tuple(getattr(act, "fcurves", ()))


def _static_object_reason(ob, what: str) -> str:
    """Why an object's world matrix may change with the frame ("" if it cannot)."""
    seen = 0
    while ob is not None and seen < 64:
        if ob.constraints:
            return f"{what} '{ob.name}' has constraints"
        anim = ob.animation_data
        if anim is not None and (anim.action is not None or len(anim.drivers) or len(anim.nla_tracks)):
            if what != "armature" or seen:
                return f"{what} '{ob.name}' is animated"
        if ob.parent is not None and ob.parent_type != "OBJECT":
            return f"{what} '{ob.name}' has a {ob.parent_type.lower()} parent"
        ob, what, seen = ob.parent, "parent", seen + 1
    return ""


def _mul(a, b):
    """a @ b for float32 4x4 arrays in single precision, as Blender multiplies bone matrices
    (each entry's four products summed in pairs, the order of its SSE product); mathutils'
    own product, more precise, leaves the pose a rounding or two off Blender's."""
    p = a[:, :, None] * b[None, :, :]
    return (p[:, 0] + p[:, 1]) + (p[:, 2] + p[:, 3])


class Predictor:
    """The action-driven pose of one bone chain (and the bones above it), in mathutils.

    Built per rig; `reason` says why the rig is not predictable ("" when it is), and is
    worked out again by `check()` whenever the armature may have changed."""

    def __init__(self, arm, chain):
        bones = arm.data.bones
        order = []
        for name in chain:  # the chain and every bone above it, parents first
            b, up = bones[name], []
            while b is not None and b.name not in order and b.name not in up:
                up.append(b.name)
                b = b.parent
            order += reversed(up)
        self.names = order
        index = {n: i for i, n in enumerate(order)}
        self.parent = [index.get(bones[n].parent.name, -1) if bones[n].parent else -1 for n in order]
        rest = [bones[n].matrix_local.copy() for n in order]
        self.rest = rest
        # each bone's matrix in its parent's, made as Blender makes it (the bone's own 3x3, its
        # head, and the parent's length along y) rather than from an inverse
        self.offset = [self._offset(bones[n]) if p >= 0 else rest[i]
                       for i, (n, p) in enumerate(zip(order, self.parent))]
        self.connected = [bones[n].parent is not None and bones[n].use_connect for n in order]
        self._offset32 = [np.array(m, np.float32) for m in self.offset]
        self.chain = [index[n] for n in chain]
        self._curves_key = None
        self._curves = {}
        self.reason = "not checked yet"

    @staticmethod
    def _offset(bone):
        m = bone.matrix.to_4x4()
        head = bone.head
        m.translation = (head[0], head[1] + bone.parent.length, head[2])
        return m

    # ------------------------------------------------------------------ checks
    def check(self, scene, arm, skin) -> str:
        """Work out (and keep) why this rig's pose cannot be predicted ("" if it can)."""
        self.reason = self._reason(scene, arm, skin)
        return self.reason

    def _reason(self, scene, arm, skin) -> str:
        r = scene.render
        if r.frame_map_old != r.frame_map_new:
            return "the scene remaps time"
        why = _static_object_reason(arm, "armature") or _static_object_reason(skin, "skin")
        if why:
            return why
        anim = arm.animation_data
        if anim is not None:
            if len(anim.drivers):
                return "the armature has drivers"
            if anim.use_nla and len(anim.nla_tracks):
                return "the armature uses the NLA"
            if anim.use_tweak_mode or anim.action_influence != 1.0 or anim.action_blend_type != "REPLACE":
                return "the armature's action is blended"
        data_anim = arm.data.animation_data
        if data_anim is not None and (len(data_anim.drivers) or data_anim.action is not None):
            return "the armature data is animated or driven"
        for pb in arm.pose.bones:
            if pb.constraints:
                return f"bone '{pb.name}' has constraints"
        for n in self.names:
            b = arm.data.bones[n]
            if not b.use_inherit_rotation or b.inherit_scale != "FULL" or not b.use_local_location \
                    or b.use_relative_parent:
                return f"bone '{n}' does not inherit its parent's full transform"
            if arm.pose.bones[n].rotation_mode == "AXIS_ANGLE":  # not rounded as Blender does
                return f"bone '{n}' rotates by axis and angle"
        if anim is not None:
            for fc in _fcurves(anim):
                if not fc.data_path.startswith("pose.bones["):
                    return f"the armature's action animates '{fc.data_path}'"
        return ""

    # ---------------------------------------------------------------- F-Curves
    def _channel_curves(self, arm):
        """{(bone index, channel): [(array index, fcurve)]}, rebuilt when the action changes."""
        anim = arm.animation_data
        curves = _fcurves(anim) if anim is not None else ()
        key = (anim.action.as_pointer() if anim is not None and anim.action else 0, len(curves))
        if key != self._curves_key:
            index = {n: i for i, n in enumerate(self.names)}
            out = {}
            for fc in curves:
                path = fc.data_path
                if fc.mute or (fc.group is not None and fc.group.mute) or not path.endswith(tuple(_SIZES)):
                    continue
                name, _, channel = path[len('pose.bones["'):].partition('"].')
                if name in index and channel in _SIZES:
                    out.setdefault((index[name], channel), []).append((fc.array_index, fc))
            self._curves, self._curves_key = out, key
        return self._curves

    def _channel(self, pb, i, channel, curves, frame):
        value = list(getattr(pb, channel))
        for k, fc in curves.get((i, channel), ()):
            if 0 <= k < len(value):
                value[k] = fc.evaluate(frame)
        return value

    # ------------------------------------------------------------------- pose
    def pose(self, scene, arm, space) -> np.ndarray:
        """Bone matrices of the chain at the scene's current frame, as the evaluation will
        give them, in the space whose inverse world matrix is `space` (nb, 4, 4). Each bone's
        armature-space pose is worked out once a frame for all the rigs of an armature (the
        fingers of a hand share their arm), until clear_frame() forgets them."""
        frame = scene.frame_current + scene.frame_subframe
        cache = _frame.setdefault((arm.as_pointer(), frame), {})
        curves = self._channel_curves(arm)
        pbs = arm.pose.bones
        pose = []
        for i, name in enumerate(self.names):
            m = cache.get(name)
            if m is None:
                m = cache[name] = self._bone(pbs[name], i, curves, frame, pose)
            pose.append(m)
        mw = space @ arm.matrix_world
        return matrices_to_array([mw @ mathutils.Matrix(pose[i].tolist()) for i in self.chain])

    def _bone(self, pb, i, curves, frame, pose):
        """Bone i's pose in armature space (float32 4x4), its parent's being pose[parent]."""
        loc = self._channel(pb, i, "location", curves, frame)
        scale = self._channel(pb, i, "scale", curves, frame)
        mode = pb.rotation_mode
        channel = _ROTATION.get(mode, "rotation_euler")
        rot = self._channel(pb, i, channel, curves, frame)
        if mode == "QUATERNION":
            q = mathutils.Quaternion(rot)
            q.normalize()
            R = q.to_matrix()
        elif mode == "AXIS_ANGLE":
            R = mathutils.Matrix.Rotation(rot[0], 3, mathutils.Vector(rot[1:]))
        else:
            R = mathutils.Euler(rot, mode).to_matrix()
        if self.connected[i]:
            loc = (0.0, 0.0, 0.0)  # Blender ignores a connected bone's location
        b = np.array(mathutils.Matrix.LocRotScale(mathutils.Vector(loc), R, mathutils.Vector(scale)),
                     np.float32)
        p = self.parent[i]
        return _mul(_mul(pose[p], self._offset32[i]), b) if p >= 0 else _mul(self._offset32[i], b)


# (armature pointer, frame) -> {bone name: its predicted armature-space pose}, for one frame
# handler's run: the rigs of one armature share the bones above them
_frame: dict = {}


def clear_frame() -> None:
    """Forget the bones' predicted poses (at the start of each frame's prediction)."""
    _frame.clear()
