"""The animator's panel: View3D > Sidebar > ODE Skin."""
import bpy

from . import adapter, live, registry
from .errors import InputError
from .props import STIFFNESS_PRESETS
from .core import forces


def _settings_ui(layout, s, bound):
    col = layout.column()
    if bound:
        col.label(text="Bones, curves, model and blend width apply on Rebuild", icon="INFO")
    col.prop(s, "armature")
    if s.armature is not None and s.armature.type == "ARMATURE":
        col.prop_search(s, "root_bone", s.armature.data, "bones")
        col.prop_search(s, "tip_bone", s.armature.data, "bones")
    else:
        col.prop(s, "root_bone")
        col.prop(s, "tip_bone")
    col.prop(s, "bones")
    if s.armature is not None:
        try:
            chain = adapter.bone_chain(s.armature, s.root_bone, s.bones, s.tip_bone)
            col.label(text=f"Chain: {adapter.chain_text(chain)}", icon="BONE_DATA")
        except InputError as e:
            col.label(text=str(e), icon="ERROR")
    row = col.row(align=True)
    row.prop(s, "curve")
    if not bound:
        row.operator("odeskin.rings_from_mesh", text="", icon="MOD_MESHDEFORM")
    col.prop(s, "model")
    col.prop(s, "formulation")
    model = forces.find(s.model)
    if model is not None and model.pose_shape:
        box = col.box()
        box.label(text=model.shape_label)
        box.prop(s, "pose_shape_curve")
        if s.curve is not None and s.curve.data.shape_keys is not None:
            box.prop_search(s, "pose_shape_key", s.curve.data.shape_keys, "key_blocks")
        else:
            box.prop(s, "pose_shape_key")
        box.prop(s, "pose_frame")
        if model.several:
            for i, item in enumerate(s.more_pose_shapes):
                row = box.row(align=True)
                row.prop(item, "curve", text=f"Pose {i + 2}")
                row.prop(item, "frame", text="")
                op = row.operator("odeskin.remove_pose_shape", text="", icon="X")
                op.index = i
            box.label(text="Add Pose Shape on a bound skin adds one more", icon="INFO")
        if model.uses_limit:
            box.prop(s, "extrapolation_limit")
    elbow = s.formulation == "ELBOW" or (s.formulation == "AUTO" and not (model and model.pose_shape))
    col.prop(s, "joint_reach" if elbow else "blend_width")
    if elbow:
        col.prop(s, "crease_room")
        col.prop(s, "thinning")
    col.separator()
    col.prop(s, "stiffness_mode")
    row = col.row(align=True)
    for key, (name, *_rest) in STIFFNESS_PRESETS.items():
        row.operator("odeskin.stiffness_preset", text=name).preset = key
    if s.stiffness_mode == "MATERIAL":
        col.prop(s, "youngs_modulus")
        col.prop(s, "thickness")
        col.prop(s, "poisson_ratio")
    else:
        col.prop(s, "rigidity")
    col.prop(s, "subdivisions")
    col.prop(s, "use_caps")
    col.prop(s, "live")
    col.prop(s, "single_pass")
    if bound:
        col.prop(s, "show_forces")


def status_text(ob) -> str:
    """The skin's status line: its last bind or evaluation, or why a linked skin is not rebuilt."""
    lib = registry.linked_library(ob)
    if lib is not None:
        return (f"Error: linked from '{lib.filepath}', read-only: not rebuilt here; make it local "
                "(Object > Library Override or Make Local) or bake it in its own file")
    return ob.odeskin.status or "Bound"


def frame_path_text(ob, scene) -> str:
    """How the skin follows frame changes: within the frame's one evaluation, or after it."""
    try:
        why = live.single_pass_reason(ob, scene)
    except Exception as e:
        why = str(e)
    if not why:
        return "Per frame: one evaluation (pose from the action's F-Curves)"
    return f"Per frame: after the frame's evaluation ({why})"


def _playback_ui(layout, ob):
    from . import compiled
    box = layout.box()
    box.row().prop(ob.odeskin, "playback", expand=True)
    rec = compiled.info(ob)
    if rec is None:
        box.label(text="Not compiled: live solve every frame", icon="INFO")
        box.operator("odeskin.compile", icon="SHAPEKEY_DATA").skin = ob.name
        return
    if compiled.is_stale(ob):
        box.label(text="Compiled data is stale (settings, pose shapes or rings changed)", icon="ERROR")
        box.operator("odeskin.compile", text="Recompile", icon="FILE_REFRESH").skin = ob.name
    else:
        box.label(text=f"Compiled on '{rec.get('target')}': {rec.get('keys')} keys, fit RMS "
                       f"{rec.get('rms', 0) * 1000:.2f} mm", icon="CHECKMARK")
        box.operator("odeskin.compile", text="Recompile", icon="SHAPEKEY_DATA").skin = ob.name


class VIEW3D_PT_odeskin(bpy.types.Panel):
    bl_label = "ODE Skin"
    bl_idname = "VIEW3D_PT_odeskin"
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "ODE Skin"

    def draw(self, context):
        layout = self.layout
        ob = context.active_object
        if registry.is_skin(ob):
            s = ob.odeskin
            layout.label(text=f"Skin: {ob.name}", icon="MOD_SKIN")
            _settings_ui(layout, s, True)
            box = layout.box()
            status = status_text(ob)
            box.label(text=status, icon="ERROR" if status.startswith("Error") else "CHECKMARK")
            box.label(text=frame_path_text(ob, context.scene))
            t = live.timings.get(ob.name)
            if t is not None:
                box.label(text=f"Last evaluation: {t.total:.2f} ms (solve {t.solve:.2f} ms)")
            row = layout.row(align=True)
            row.operator("odeskin.rebuild", icon="FILE_REFRESH")
            row.operator("odeskin.unbind", icon="X")
            row = layout.row(align=True)
            row.operator("odeskin.add_pose_shape", icon="SCULPTMODE_HLT")
            row.operator("odeskin.bake", icon="SHAPEKEY_DATA")
            layout.operator("odeskin.drive_mesh", icon="MOD_MESHDEFORM")
            _playback_ui(layout, ob)
        else:
            s = context.scene.odeskin
            layout.label(text="New skin")
            _settings_ui(layout, s, False)
            if s.status:
                layout.label(text=s.status, icon="ERROR" if s.status.startswith("Error") else "INFO")
            layout.operator("odeskin.bind", icon="ARMATURE_DATA")


classes = (VIEW3D_PT_odeskin,)
register, unregister = bpy.utils.register_classes_factory(classes)
