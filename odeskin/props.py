"""Rig settings, stored in the .blend: on each skin object, and on the scene as the template for Bind."""
import bpy
from bpy.props import (BoolProperty, CollectionProperty, EnumProperty, FloatProperty, IntProperty,
                       PointerProperty, StringProperty)

from . import display, live
from .core import forces, patches

_model_items = {"key": None, "items": []}  # kept alive: Blender holds their strings


def model_items(self=None, context=None):
    """The Force Model menu, read from the force-model table (odeskin.core.forces)."""
    table = forces.models()
    if _model_items["key"] != table:
        _model_items["items"] = [(m.id, m.name, m.description, m.code) for m in table]
        _model_items["key"] = table
    return _model_items["items"]


FORMULATION_ITEMS = [
    ("AUTO", "Automatic",
     "Elbow for the linear model, Joint Frame for models with a pose shape"),
    ("ELBOW", "Elbow",
     "Key rings near each joint, the rest rigid on its bones; the joint's curves wrap round the "
     "bend, keep their volume by a pressure and crease on the inside by contact"),
    ("JOINT_FRAME", "Joint Frame",
     "Solve each patch in a frame that turns smoothly about its joint: keeps volume, no folds"),
    ("PLAIN", "Plain",
     "The paper as written: key rings move rigidly, forces are transformed, solved in world space"),
]
# stiffness presets: (name, description, E in Pa, h in m, nu).  A starting point, not measured
# material data; what a skin shows is D at bind / D now (see Young's Modulus).
STIFFNESS_PRESETS = {
    "SOFT_FLESH": ("Soft Flesh", "A thick, soft layer (E 500 Pa, h 10 cm, nu 0.45): sculpted bulges "
                                 "and creases show strongly", 500.0, 0.10, 0.45),
    "RUBBER": ("Rubber", "A thin, stiff, nearly incompressible sheet (E 1 MPa, h 1 cm, nu 0.49)",
               1.0e6, 0.01, 0.49),
    "SKIN_OVER_BONE": ("Skin over Bone", "A taut layer over bone (E 20 kPa, h 4 cm, nu 0.45): sculpted "
                                         "bulges and creases show the least", 2.0e4, 0.04, 0.45),
}
STIFFNESS_ITEMS = [
    ("MATERIAL", "Material", "Flexural rigidity from Young's modulus, thickness and Poisson's ratio"),
    ("DIRECT", "Rigidity", "Set the flexural rigidity D directly"),
]
# settings copied from the scene template to a skin at bind time
SETTINGS = ("armature", "root_bone", "tip_bone", "bones", "curve", "model", "formulation", "pose_shape_curve",
            "pose_shape_key", "pose_frame", "extrapolation_limit", "stiffness_mode",
            "youngs_modulus", "thickness", "poisson_ratio", "rigidity", "subdivisions",
            "blend_width", "joint_reach", "crease_room", "thinning", "use_caps", "live", "single_pass",
            "show_forces")


def _is_armature(self, obj):
    return obj.type == "ARMATURE"


def _is_curve(self, obj):
    return obj.type == "CURVE"


def _forces_update(self, context):
    """Show or hide the force field of a bound skin."""
    if not self.is_bound:
        return
    if self.show_forces:
        live.evaluate_safely(self.id_data, context.evaluated_depsgraph_get())
    else:
        display.hide(self.id_data)


def _live_update(self, context):
    """Re-evaluate a bound skin when a live setting changes."""
    if not self.is_bound:
        return
    live.evaluate_safely(self.id_data, context.evaluated_depsgraph_get())


def _playback_update(self, context):
    from . import playback
    playback.playback_update(self)


PLAYBACK_ITEMS = [
    ("LIVE", "Live", "Solve the ODE skin every frame (authoring; the reference the compiled data matches)"),
    ("COMPILED", "Compiled", "Play the compiled corrective shape keys under an Armature modifier: "
                             "native Blender data, no Python per frame, plays without odeskin"),
]


class ODESKIN_PG_pose_shape(bpy.types.PropertyGroup):
    """One more sculpted pose of the Several Poses model."""
    curve: PointerProperty(type=bpy.types.Object, poll=_is_curve, name="Pose Shape Curves",
                           description="Curve object holding the skin sculpted at this pose (same rings "
                                       "and points as the rest curves)")
    frame: IntProperty(name="Pose Frame", default=1,
                       description="Frame at which the armature holds this pose")


class ODESKIN_PG_rig(bpy.types.PropertyGroup):
    armature: PointerProperty(type=bpy.types.Object, poll=_is_armature, name="Armature",
                              description="Armature whose bones drive the skin")
    root_bone: StringProperty(name="Root Bone",
                              description="First bone of the limb; without a tip bone its children are "
                                          "followed to the end of the hierarchy")
    tip_bone: StringProperty(name="Tip Bone",
                             description="Last bone of the limb (optional): the chain is the tip bone and "
                                         "its parents up to the root bone")
    bones: StringProperty(name="Bone Chain",
                          description="Optional comma-separated bone names from root to tip "
                                      "(used instead of following the root bone's children)")
    curve: PointerProperty(type=bpy.types.Object, poll=_is_curve, name="Rest Curves",
                           description="Curve object with one closed spline per cross-section ring, "
                                       "root to tip, all with the same point count (never modified)")
    model: EnumProperty(items=model_items, name="Force Model", default=forces.LINEAR.code,
                        description="How the sculpting-force field changes from the rest pose")
    formulation: EnumProperty(items=FORMULATION_ITEMS, name="Formulation", default="AUTO",
                              description="How the ODE curves of a patch are carried across its joint "
                                          "(used at bind)")
    pose_shape_curve: PointerProperty(
        type=bpy.types.Object, poll=_is_curve, name="Pose Shape Curves",
        description="Curve object holding the final pose shape (interpolation) or the adjacent "
                    "pose shape (extrapolation): the skin sculpted at the Pose Frame, same rings "
                    "and points as the rest curves")
    pose_shape_key: StringProperty(
        name="Pose Shape Key",
        description="Shape key of the rest curves holding the final or adjacent pose shape "
                    "(used when no Pose Shape Curves are set)")
    pose_frame: IntProperty(name="Pose Frame", default=1,
                            description="Frame at which the armature holds the pose of the pose shape")
    more_pose_shapes: CollectionProperty(
        type=ODESKIN_PG_pose_shape, name="More Pose Shapes",
        description="Several Poses: the sculpted poses after the first, each a curve object and "
                    "the frame of its pose (each joint bent by a different angle in each)")
    extrapolation_limit: FloatProperty(name="Limit", default=0.0, min=0.0, soft_max=10.0,
                                       description="Largest theta / theta_a the extrapolation model "
                                                   "reaches, so the sculpt stops growing past that "
                                                   "multiple of the adjacent pose's bend (0 = no limit)")
    stiffness_mode: EnumProperty(items=STIFFNESS_ITEMS, name="Stiffness", default="MATERIAL",
                                 description="How the curves' flexural rigidity is given",
                                 update=_live_update)
    youngs_modulus: FloatProperty(name="Young's Modulus (E)", default=1000.0, min=1e-6, soft_max=1e6,
                                  description="Young's modulus E of the skin material (Pa, with the thickness "
                                              "in metres). Bind reproduces your rings at any stiffness; "
                                              "afterwards the sculpted bulges and creases scale by D at "
                                              "bind / D now (stiffer: flatter, softer: stronger)",
                                  update=_live_update)
    thickness: FloatProperty(name="Thickness (h)", default=0.1, min=1e-6, soft_max=10.0,
                             description="Skin thickness h (m); the rigidity D grows with its cube",
                             update=_live_update)
    poisson_ratio: FloatProperty(name="Poisson's Ratio (nu)", default=0.3, min=0.0, max=0.499,
                                 description="Poisson's ratio nu of the skin material, in [0, 0.5) (about 0.45 for "
                                         "flesh); D grows by 1 / (1 - nu^2)",
                                 update=_live_update)
    rigidity: FloatProperty(name="Rigidity (D)", default=0.0916, min=1e-9, soft_max=1e6,
                            description="Flexural rigidity D = E h^3 / (12 (1 - nu^2)) (N m); only its ratio to "
                                        "the value at bind changes the skin",
                            update=_live_update)
    subdivisions: IntProperty(name="Resolution", default=4, min=1, soft_max=64, max=512,
                              description="Skin rings per cross-section interval along u "
                                          "(1 = only the input rings); changing it rebuilds the topology",
                              update=_live_update)
    blend_width: FloatProperty(name="Blend Width", default=1.0, min=0.05, max=1.0, subtype="FACTOR",
                               description="Joint Frame and Plain: share of each patch over which the "
                                           "joint turns (1 = mid-bone to mid-bone); used at bind")
    joint_reach: FloatProperty(name="Joint Reach", default=patches.JOINT_REACH, min=0.5, max=4.0,
                               description="Elbow: how far either side of a joint the skin bends, in "
                                           "limb radii at the joint; beyond it the skin rides rigidly "
                                           "on its bone. Used at bind")
    crease_room: FloatProperty(name="Crease Room", default=0.0, min=0.0, soft_max=0.1, subtype="DISTANCE",
                               unit="LENGTH", update=_live_update,
                               description="Elbow: the least width of the soft wall that keeps the two "
                                           "sides of a crease apart (0 = half the skin's ring spacing). "
                                           "Drive Mesh sets it to the driven mesh's edge length on the "
                                           "limb, so that mesh's faces have room to follow the crease")
    thinning: FloatProperty(name="Thinning", default=0.0, min=0.0, max=0.5, update=_live_update,
                            description="Elbow: the flesh's Poisson's ratio. Skin stretched round the "
                                        "outside of a bend draws in by its stretch to the minus this "
                                        "(0 = off; 0.45, the physical reference's, thins the outer "
                                        "elbow as the solid does; the volume the joint gives up goes "
                                        "to the skin just beyond its key rings, as the solid's does)")
    use_caps: BoolProperty(name="End Caps", default=False,
                           description="Close both ends of the skin with a polygon",
                           update=_live_update)
    live: BoolProperty(name="Live Update", default=True,
                       description="Rebuild the skin on frame changes and while posing",
                       update=_live_update)
    single_pass: BoolProperty(
        name="One Evaluation per Frame", default=True,
        description="Where the armature is driven by its action's F-Curves alone, write the skin "
                    "before Blender evaluates the frame, so the scene is evaluated once per frame "
                    "instead of twice (checked against the evaluated pose every frame; used in "
                    "files with a few hundred objects or more, where it pays)")
    show_forces: BoolProperty(
        name="Show Forces", default=False, update=_forces_update,
        description="Draw the sculpting forces as arrows along the curves in the viewport, and "
                    "write their magnitude to the skin's 'odeskin_force' colour attribute (blue: "
                    "none, red: the largest) for any render engine")
    playback: EnumProperty(items=PLAYBACK_ITEMS, name="Playback", default="LIVE", update=_playback_update,
                           description="Live: the ODE solve every frame. Compiled: the corrective shape keys "
                                       "Compile made, played natively (Compile first)")
    # state written by the add-on
    is_bound: BoolProperty(name="Bound", default=False, options={"HIDDEN"},
                           description="This object is a skin made by odeskin")
    bound_chain: StringProperty(name="Bound Bones", options={"HIDDEN"},
                                description="Bone chain the skin was bound to, one name per line")
    bind_id: IntProperty(name="Bind Id", options={"HIDDEN"}, description="Identifies the stored bind")
    topology: StringProperty(name="Topology", options={"HIDDEN"},
                             description="Resolution the mesh topology was built for")
    status: StringProperty(name="Status", description="Last result of binding or evaluating the skin")


classes = (ODESKIN_PG_pose_shape, ODESKIN_PG_rig)

# settings renamed since odeskin 0.1.0: old name -> new name
RENAMED = {"target_curve": "pose_shape_curve", "target_shape_key": "pose_shape_key",
           "target_frame": "pose_frame"}


def migrate(owner) -> bool:
    """Carry settings saved under their 0.1.0 names (an object's or scene's odeskin) over to
    today's names; returns True if anything was moved."""
    store = owner.bl_system_properties_get() if hasattr(owner, "bl_system_properties_get") else owner
    group = store.get("odeskin") if store is not None else None
    if group is None or not hasattr(group, "keys"):
        return False
    moved = False
    for old, new in RENAMED.items():
        if old in group.keys():
            value = group[old]
            if value is not None:
                setattr(owner.odeskin, new, value)
            del group[old]
            moved = True
    return moved


def register():
    for c in classes:
        bpy.utils.register_class(c)
    bpy.types.Object.odeskin = PointerProperty(type=ODESKIN_PG_rig, name="ODE Skin",
                                               description="odeskin rig settings of this skin")
    bpy.types.Scene.odeskin = PointerProperty(type=ODESKIN_PG_rig, name="ODE Skin Template",
                                              description="Settings used by Bind for a new skin")


def unregister():
    del bpy.types.Scene.odeskin
    del bpy.types.Object.odeskin
    for c in reversed(classes):
        bpy.utils.unregister_class(c)
