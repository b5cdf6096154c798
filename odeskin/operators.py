"""Operators: bind, unbind, rebuild. Scriptable by name, or from the panel's selection."""
from types import SimpleNamespace

import bpy
from bpy.props import BoolProperty, EnumProperty, FloatProperty, IntProperty, StringProperty

from . import adapter, bake, compiled, drive, registry, rings, skin as skin_mod
from .core import forces, patches
from .errors import InputError
from .props import FORMULATION_ITEMS, SETTINGS, model_items


def _progress(context):
    """window_manager progress in the UI, printed lines headless."""
    wm = context.window_manager
    if bpy.app.background:
        return (lambda value, text: print(f"odeskin: {value * 100:3.0f}% {text}", flush=True)), (lambda: None)
    wm.progress_begin(0, 100)

    def step(value, text):
        wm.progress_update(int(value * 100))
    return step, wm.progress_end


def _scene_in_object_or_pose_mode(cls, context, doing: str) -> bool:
    """The poll of the operators that read objects: a scene, in Object or Pose Mode."""
    if context.scene is None:
        cls.poll_message_set("No scene")
        return False
    if context.mode not in {"OBJECT", "POSE"}:
        cls.poll_message_set(f"Switch to Object or Pose Mode {doing}")
        return False
    return True


class ODESKIN_OT_bind(bpy.types.Operator):
    """Bind a skin to armature bones: compute key rings, weights and force fields, and build the skin mesh"""
    bl_idname = "odeskin.bind"
    bl_label = "Bind ODE Skin"
    bl_options = {"REGISTER", "UNDO"}

    armature: StringProperty(name="Armature", description="Armature object name (default: the panel's)")
    root_bone: StringProperty(name="Root Bone", description="First bone of the chain (default: the panel's)")
    tip_bone: StringProperty(name="Tip Bone", description="Last bone of the chain (default: the panel's; "
                                                          "empty: follow the root bone's children)")
    bones: StringProperty(name="Bone Chain", description="Comma-separated bone names, root to tip")
    curve: StringProperty(name="Rest Curves", description="Curve object name (default: the panel's)")
    model: EnumProperty(items=model_items, name="Force Model", description="Force model (default: the panel's)")
    formulation: EnumProperty(items=FORMULATION_ITEMS, name="Formulation",
                              description="Patch formulation (default: the panel's)")
    pose_shape_curve: StringProperty(name="Pose Shape Curves",
                                     description="Curve object with the final or adjacent pose shape")
    pose_shape_key: StringProperty(name="Pose Shape Key",
                                   description="Shape key of the rest curves with the final or adjacent pose shape")
    pose_frame: IntProperty(name="Pose Frame", description="Frame at which the armature holds the pose shape's pose")
    more_pose_shapes: StringProperty(name="More Pose Shapes",
                                     description="Several Poses: the poses after the first, as "
                                                 "'Curves:frame, Curves:frame' (default: the panel's)")
    extrapolation_limit: FloatProperty(name="Limit", min=0.0,
                                       description="Largest theta / theta_a of the extrapolation model (0 = none)")
    blend_width: FloatProperty(name="Blend Width", min=0.05, max=1.0, default=1.0,
                               description="Share of each patch over which the joint turns (1 = mid-bone to mid-bone)")
    joint_reach: FloatProperty(name="Joint Reach", min=0.5, max=4.0, default=patches.JOINT_REACH,
                               description="Elbow: how far either side of a joint the skin bends, in limb radii")
    crease_room: FloatProperty(name="Crease Room", min=0.0, default=0.0, subtype="DISTANCE", unit="LENGTH",
                               description="Elbow: the least width of the soft wall in a crease, in metres "
                                           "(0 = half the skin's ring spacing)")
    thinning: FloatProperty(name="Thinning", min=0.0, max=0.5, default=0.0,
                            description="Elbow: the flesh's Poisson's ratio, by which skin stretched round "
                                        "the outside of a bend draws in (0 = off)")
    subdivisions: IntProperty(name="Resolution", min=1, max=512, default=4,
                              description="Skin rings per cross-section interval")
    skin: StringProperty(name="Skin Object", description="Name of the output mesh object (default: <curve>.skin)")

    @classmethod
    def poll(cls, context):
        return _scene_in_object_or_pose_mode(cls, context, "to bind")

    def _params(self, context):
        tpl = context.scene.odeskin
        p = SimpleNamespace(**{n: getattr(tpl, n) for n in SETTINGS})
        # selection fills what the panel leaves empty
        for ob in context.selected_objects if hasattr(context, "selected_objects") else ():
            if ob.type == "ARMATURE" and p.armature is None:
                p.armature = ob
            elif ob.type == "CURVE" and p.curve is None:
                p.curve = ob
        for name in ("armature", "curve", "pose_shape_curve"):
            if self.properties.is_property_set(name) and getattr(self, name):
                ob = bpy.data.objects.get(getattr(self, name))
                if ob is None:
                    raise InputError(f"no object named '{getattr(self, name)}'")
                setattr(p, name, ob)
        p.more_pose_shapes = skin_mod.more_pose_shapes(tpl)
        if self.properties.is_property_set("more_pose_shapes"):
            p.more_pose_shapes = []
            for item in filter(None, (s.strip() for s in self.more_pose_shapes.split(","))):
                name, _, frame = item.rpartition(":")
                ob = bpy.data.objects.get(name)
                if ob is None or not frame.strip().lstrip("-").isdigit():
                    raise InputError(f"more pose shapes: '{item}' is not 'Curves:frame' with an existing object")
                p.more_pose_shapes.append((ob, int(frame)))
        for name in ("root_bone", "tip_bone", "bones", "model", "formulation", "pose_shape_key",
                     "pose_frame", "extrapolation_limit", "blend_width", "joint_reach", "crease_room",
                     "thinning", "subdivisions"):
            if self.properties.is_property_set(name):
                setattr(p, name, getattr(self, name))
        return p

    def execute(self, context):
        step, end = _progress(context)
        try:
            params = self._params(context)
            skin = skin_mod.bind(context, params, self.skin, progress=step)
        except InputError as e:
            self.report({"ERROR"}, f"odeskin: {e}")
            context.scene.odeskin.status = f"Error: {e}"
            return {"CANCELLED"}
        finally:
            end()
        context.scene.odeskin.status = skin.odeskin.status
        self.report({"INFO"}, f"odeskin: '{skin.name}' {skin.odeskin.status}")
        return {"FINISHED"}


class _SkinOperator:
    """Shared by the operators that act on a bound skin: by name, or the active object."""

    @classmethod
    def poll(cls, context):
        scene = context.scene
        if scene is None or not (registry.is_skin(context.active_object) or registry.skins_in(scene)):
            cls.poll_message_set("Select an ODE skin (the mesh made by Bind ODE Skin)")
            return False
        return True

    def _skin(self, context):
        ob = bpy.data.objects.get(self.skin) if self.skin else context.active_object
        if not registry.is_skin(ob):
            name = self.skin or getattr(ob, "name", "the active object")
            self.report({"ERROR"}, f"odeskin: '{name}' is not an ODE skin")
            return None
        return ob

    def _run(self, context, ob, work):
        """Run work(progress) with progress shown; errors go to the report and the skin's status."""
        step, end = _progress(context)
        try:
            return work(step)
        except InputError as e:
            ob.odeskin.status = f"Error: {e}"
            self.report({"ERROR"}, f"odeskin: {e}")
            return None
        finally:
            end()


SKIN_NAME = dict(name="Skin Object", description="Skin object name (default: the active object)")


class ODESKIN_OT_unbind(_SkinOperator, bpy.types.Operator):
    """Remove the rig from the active skin (the armature and curves are left as they are)"""
    bl_idname = "odeskin.unbind"
    bl_label = "Unbind ODE Skin"
    bl_options = {"REGISTER", "UNDO"}

    skin: StringProperty(**SKIN_NAME)
    keep_mesh: BoolProperty(name="Keep Mesh", default=False,
                            description="Keep the skin as a plain mesh instead of deleting it")

    def execute(self, context):
        ob = self._skin(context)
        if ob is None:
            return {"CANCELLED"}
        name = ob.name
        skin_mod.unbind(ob, self.keep_mesh)
        self.report({"INFO"}, f"odeskin: unbound '{name}'")
        return {"FINISHED"}


class ODESKIN_OT_rebuild(_SkinOperator, bpy.types.Operator):
    """Bind the active skin again from its armature and curves with its current settings"""
    bl_idname = "odeskin.rebuild"
    bl_label = "Rebuild ODE Skin"
    bl_options = {"REGISTER", "UNDO"}

    skin: StringProperty(**SKIN_NAME)

    def execute(self, context):
        ob = self._skin(context)
        if ob is None:
            return {"CANCELLED"}
        params = SimpleNamespace(**{n: getattr(ob.odeskin, n) for n in SETTINGS},
                                 more_pose_shapes=skin_mod.more_pose_shapes(ob.odeskin))
        if self._run(context, ob, lambda step: skin_mod.bind(context, params, ob.name, progress=step)) is None:
            return {"CANCELLED"}
        self.report({"INFO"}, f"odeskin: '{ob.name}' {ob.odeskin.status}")
        return {"FINISHED"}


class ODESKIN_OT_bake(_SkinOperator, bpy.types.Operator):
    """Bake the active skin over a frame range into shape keys, so the file renders without odeskin"""
    bl_idname = "odeskin.bake"
    bl_label = "Bake ODE Skin"
    bl_options = {"REGISTER", "UNDO"}

    skin: StringProperty(**SKIN_NAME)
    frame_start: IntProperty(name="Start", description="First frame to bake (default: the scene's)")
    frame_end: IntProperty(name="End", description="Last frame to bake (default: the scene's)")

    def execute(self, context):
        ob = self._skin(context)
        if ob is None:
            return {"CANCELLED"}
        scene = context.scene
        start = self.frame_start if self.properties.is_property_set("frame_start") else scene.frame_start
        end = self.frame_end if self.properties.is_property_set("frame_end") else scene.frame_end
        n = self._run(context, ob, lambda step: bake.bake(context, ob, start, end, progress=step))
        if n is None:
            return {"CANCELLED"}
        self.report({"INFO"}, f"odeskin: baked {n} frames of '{ob.name}'")
        return {"FINISHED"}


class ODESKIN_OT_add_pose_shape(_SkinOperator, bpy.types.Operator):
    """Make the skin at this frame into the final (or adjacent) pose shape: a curve object to sculpt, set on the skin with this frame. Sculpt it, then Rebuild"""
    bl_idname = "odeskin.add_pose_shape"
    bl_label = "Add Pose Shape"
    bl_options = {"REGISTER", "UNDO"}

    skin: StringProperty(**SKIN_NAME)
    model: EnumProperty(items=model_items, name="Force Model",
                        description="Model that uses the pose shape (default: the skin's, or Interpolation)")

    def execute(self, context):
        ob = self._skin(context)
        if ob is None:
            return {"CANCELLED"}
        if self.properties.is_property_set("model"):
            model = self.model
        else:  # the skin's model if it takes a pose shape, else interpolation
            model = ob.odeskin.model
            if not getattr(forces.find(model), "pose_shape", ""):
                model = forces.INTERPOLATION.id
        shape = self._run(context, ob, lambda step: skin_mod.add_pose_shape(context, ob, model))
        if shape is None:
            return {"CANCELLED"}
        ob.odeskin.status = (f"Pose shape '{shape.name}' made at frame {ob.odeskin.pose_frame}: "
                             "sculpt it, then press Rebuild")
        self.report({"INFO"}, f"odeskin: {ob.odeskin.status}")
        return {"FINISHED"}


class ODESKIN_OT_rings_from_mesh(bpy.types.Operator):
    """Slice a character mesh along a bone chain into a curve object of cross-section rings, ready to bind (the mesh is not changed)"""
    bl_idname = "odeskin.rings_from_mesh"
    bl_label = "Rings from Mesh"
    bl_options = {"REGISTER", "UNDO"}

    mesh: StringProperty(name="Mesh", description="Character mesh to slice (default: the selected mesh)")
    armature: StringProperty(name="Armature", description="Armature object name (default: the panel's)")
    root_bone: StringProperty(name="Root Bone", description="First bone of the chain (default: the panel's)")
    tip_bone: StringProperty(name="Tip Bone", description="Last bone of the chain (default: the panel's)")
    vertex_group: StringProperty(name="Vertex Group",
                                 description="Slice only the faces in this vertex group (default: the faces "
                                             "the chain's bones weight)")
    threshold: FloatProperty(name="Weight Threshold", min=0.0, max=1.0, default=0.5,
                             description="Least weight a face's vertices need to be sliced")
    rings: IntProperty(name="Rings", min=4, max=512, default=24,
                       description="Cross-section rings, spread evenly over the part that is one loop")
    points: IntProperty(name="Points", min=3, max=1024, default=32,
                        description="Points per ring, evenly by arc length")
    name: StringProperty(name="Curve Name", description="Name of the new curve object (default: <mesh>.rings)")

    @classmethod
    def poll(cls, context):
        return _scene_in_object_or_pose_mode(cls, context, "to slice a mesh")

    def execute(self, context):
        tpl = context.scene.odeskin
        mesh = bpy.data.objects.get(self.mesh) if self.mesh else None
        if mesh is None and not self.mesh:
            ob = context.active_object
            mesh = ob if ob is not None and ob.type == "MESH" and not registry.is_skin(ob) else None
            if mesh is None:
                mesh = next((o for o in context.selected_objects
                             if o.type == "MESH" and not registry.is_skin(o)), None)
        arm = bpy.data.objects.get(self.armature) if self.armature else tpl.armature
        root = self.root_bone or tpl.root_bone
        tip = self.tip_bone if self.properties.is_property_set("tip_bone") else tpl.tip_bone
        step, end = _progress(context)
        try:
            if self.mesh and mesh is None:
                raise InputError(f"no object named '{self.mesh}'")
            curve, chain, res = rings.rings_from_mesh(
                context, mesh, arm, root, tip, self.vertex_group, self.threshold, self.rings,
                self.points, self.name, progress=step)
        except InputError as e:
            self.report({"ERROR"}, f"odeskin: {e}")
            tpl.status = f"Error: {e}"
            return {"CANCELLED"}
        finally:
            end()
        tpl.armature, tpl.curve = arm, curve
        tpl.root_bone, tpl.tip_bone = chain[0], chain[-1]
        where = f"; stopped at {res.stopped}" if res.stopped else ""
        tpl.status = (f"'{curve.name}': {self.rings} rings x {self.points} points along "
                      f"{adapter.chain_text(chain)}{where}")
        self.report({"INFO"}, f"odeskin: {tpl.status}")
        return {"FINISHED"}


class ODESKIN_OT_drive_mesh(_SkinOperator, bpy.types.Operator):
    """Make a character mesh follow the active skin: a Surface Deform after its Armature modifier, through a vertex group that fades to the mesh's own deformation towards the limb's root and tip"""
    bl_idname = "odeskin.drive_mesh"
    bl_label = "Drive Mesh"
    bl_options = {"REGISTER", "UNDO"}

    skin: StringProperty(**SKIN_NAME)
    mesh: StringProperty(name="Mesh", description="Character mesh to drive (default: the selected mesh "
                                                  "that is not a skin)")
    fade_root: FloatProperty(name="Root Blend", min=0.0, max=10.0, default=1.5,
                             description="Length, in limb radii from the first ring, over which the mesh "
                                         "goes from its own deformation to the skin's (at most up to where "
                                         "the skin starts to bend at its first joint)")
    fade_tip: FloatProperty(name="Tip Blend", min=0.0, max=10.0, default=1.0,
                            description="Length, in limb radii before the last ring, over which the mesh "
                                        "goes back to its own deformation (at most from where the skin "
                                        "stops bending at its last joint)")

    def execute(self, context):
        ob = self._skin(context)
        if ob is None:
            return {"CANCELLED"}
        if self.mesh:
            mesh = bpy.data.objects.get(self.mesh)
            if mesh is None:
                self.report({"ERROR"}, f"odeskin: no object named '{self.mesh}'")
                return {"CANCELLED"}
        else:
            mesh = next((o for o in context.selected_objects
                         if o.type == "MESH" and not registry.is_skin(o)), None)
        mod = self._run(context, ob, lambda step: drive.drive_mesh(context, ob, mesh, self.fade_root,
                                                                     self.fade_tip))
        if mod is None:
            return {"CANCELLED"}
        self.report({"INFO"}, f"odeskin: '{ob.name}' drives '{mesh.name}' (its modifier '{mod.name}'); "
                              "the skin is hidden")
        return {"FINISHED"}


class ODESKIN_OT_remove_pose_shape(bpy.types.Operator):
    """Take one of the Several Poses model's later pose shapes off the list (its curve object is kept; Rebuild to apply)"""
    bl_idname = "odeskin.remove_pose_shape"
    bl_label = "Remove Pose Shape"
    bl_options = {"REGISTER", "UNDO"}

    index: IntProperty(name="Index", min=0, description="Which of the later pose shapes (0 = the second pose)")

    def execute(self, context):
        ob = context.active_object
        s = ob.odeskin if registry.is_skin(ob) else context.scene.odeskin
        if self.index >= len(s.more_pose_shapes):
            self.report({"ERROR"}, f"odeskin: there is no pose shape {self.index + 2}")
            return {"CANCELLED"}
        s.more_pose_shapes.remove(self.index)
        return {"FINISHED"}


class ODESKIN_OT_compile(bpy.types.Operator):
    """Fit the live skin, sampled over its joints' pose space, as corrective shape keys with native drivers under an Armature modifier: playback at the Armature modifier's speed, in files that play without odeskin"""
    bl_idname = "odeskin.compile"
    bl_label = "Compile ODE Skin"
    bl_options = {"REGISTER", "UNDO"}

    skin: StringProperty(name="Skin Object", description="Skin to compile (empty: every bound skin in the "
                                                         "file; the panel passes the active skin)")
    swing_limit: FloatProperty(name="Swing Limit", default=150.0, min=5.0, max=175.0,
                               description="Largest bend of each joint the compiled data covers, in degrees "
                                           "in every swing direction; a pose beyond it holds the shape at the limit")
    twist_limit: FloatProperty(name="Twist Limit", default=90.0, min=0.0, max=180.0,
                               description="Largest twist of each joint about its bone the compiled data covers, "
                                           "in degrees either way (0: twist is not compiled)")
    use_animation: BoolProperty(name="From Animation", default=False,
                                description="Take each joint's range from the scene's frames instead "
                                            "(narrower: a closer fit and fewer shape keys for that motion)")
    samples: IntProperty(name="Samples", default=0, min=0, soft_max=5000,
                         description="Poses the live skin is sampled at (0: eight per shape key, at least 200)")
    swing_step: FloatProperty(name="Swing Step", default=compiled.DEFAULT_SWING_STEP, min=5.0, max=175.0,
                              description="Degrees of bend between the shapes along each swing direction "
                                          "(smaller: a closer fit, more shape keys)")
    directions: IntProperty(name="Directions", default=compiled.DEFAULT_DIRECTIONS, min=1, max=16,
                            description="Swing directions round each bone that get their own shapes "
                                        "(1: one shape per bend, for hinges)")

    @classmethod
    def poll(cls, context):
        return _scene_in_object_or_pose_mode(cls, context, "to compile")

    def execute(self, context):
        if self.skin:
            ob = bpy.data.objects.get(self.skin)
            if not registry.is_skin(ob):
                self.report({"ERROR"}, f"odeskin: '{self.skin}' is not an ODE skin")
                return {"CANCELLED"}
            skins = [ob]
        else:
            skins = registry.all_skins()
            if not skins:
                self.report({"ERROR"}, "odeskin: no bound skin to compile")
                return {"CANCELLED"}
        step, end = _progress(context)
        try:
            res = compiled.compile_skins(context, skins, self.swing_limit, self.twist_limit,
                                         self.use_animation, self.samples, progress=step,
                                         swing_step=self.swing_step, directions=self.directions)
        except InputError as e:
            for ob in skins:
                ob.odeskin.status = f"Error: {e}"
            self.report({"ERROR"}, f"odeskin: {e}")
            return {"CANCELLED"}
        finally:
            end()
        text = (f"Compiled: {res['keys']} shape keys from {res['samples']} poses in {res['seconds']:.1f} s; "
                f"off the live skin by {res['rms'] * 1000:.2f} mm RMS ({res['max'] * 1000:.1f} mm at most) at "
                f"the poses fitted, {res['validation_rms'] * 1000:.2f} mm RMS at poses kept back "
                f"(blending alone: {res['lbs_rms'] * 1000:.2f} mm)"
                + (f"; {res['failed']} poses left out where the live solve threw the skin off the limb"
                   if res["failed"] else ""))
        for ob in skins:
            ob.odeskin.status = text
        self.report({"INFO"}, f"odeskin: {len(skins)} skin(s) {text}")
        return {"FINISHED"}


def _preset_items(self, context):
    from .props import STIFFNESS_PRESETS
    return [(k, v[0], v[1]) for k, v in STIFFNESS_PRESETS.items()]


class ODESKIN_OT_stiffness_preset(bpy.types.Operator):
    """Set Young's modulus, thickness and Poisson's ratio from a preset (of the active skin, or of the settings for a new skin)"""
    bl_idname = "odeskin.stiffness_preset"
    bl_label = "Stiffness Preset"
    bl_options = {"REGISTER", "UNDO"}

    preset: EnumProperty(items=_preset_items, name="Preset", description="The material to start from")
    skin: StringProperty(name="Skin Object", description="Skin object name (default: the active skin, "
                                                         "or the settings for a new skin)")

    def execute(self, context):
        from .props import STIFFNESS_PRESETS
        ob = bpy.data.objects.get(self.skin) if self.skin else context.active_object
        s = ob.odeskin if registry.is_skin(ob) else context.scene.odeskin
        _, _, E, h, nu = STIFFNESS_PRESETS[self.preset]
        s.stiffness_mode = "MATERIAL"
        s.youngs_modulus, s.thickness, s.poisson_ratio = E, h, nu
        return {"FINISHED"}


classes = (ODESKIN_OT_rings_from_mesh, ODESKIN_OT_bind, ODESKIN_OT_unbind, ODESKIN_OT_rebuild, ODESKIN_OT_bake,
           ODESKIN_OT_add_pose_shape, ODESKIN_OT_drive_mesh, ODESKIN_OT_remove_pose_shape,
           ODESKIN_OT_stiffness_preset, ODESKIN_OT_compile)
register, unregister = bpy.utils.register_classes_factory(classes)
