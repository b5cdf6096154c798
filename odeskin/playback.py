"""Playback of a compiled skin: Live or Compiled, switched without rebinding; what a compile
left on a skin (its record, its signature, staleness); removing it.

A compile (compiled.py) writes on the mesh that shows the skin a reference key and one shape
key per basis function, named 'ode:<skin>:<bone>:<node>'; on a ring-bound skin also an Armature
modifier ('ODE Skin Compiled'); it turns a driven character's Surface Deform for the skin off.
Live mutes the keys and turns the Surface Deform (or the skin's live solve) back on and the
compiled Armature modifier off.
"""
from __future__ import annotations

import hashlib

import bpy
import numpy as np

from . import adapter, drive, live, registry
from .errors import InputError

KEY_PREFIX = "ode:"
BASIS_NAME = "ODE Basis"
ARMATURE_MOD = "ODE Skin Compiled"
DATA_KEY = "odeskin_compiled"


# ----------------------------------------------------------------- what a skin drives
def driven_meshes(skin) -> list:
    """The character meshes this skin drives through Drive Mesh's Surface Deform."""
    name = drive.names(skin)
    out = []
    for ob in bpy.data.objects:
        if ob.type == "MESH" and ob is not skin:
            mod = ob.modifiers.get(name)
            if mod is not None and mod.type == "SURFACE_DEFORM" and mod.target == skin:
                out.append(ob)
    return out


def signature(skin) -> str:
    """What the live skin depends on: the stored rig, the settings that change a frame's solve.
    A compile records it; a different one now means the compiled data is stale."""
    s = skin.odeskin
    h = hashlib.sha1()
    arrays = adapter.load(skin) or {}
    for k in sorted(arrays):
        h.update(k.encode())
        h.update(np.ascontiguousarray(arrays[k], dtype=np.float64).tobytes())
    try:
        D = live.stiffness(s)
    except InputError:
        D = float("nan")
    h.update(repr((s.bind_id, s.subdivisions, bool(s.use_caps), round(D, 12), round(s.crease_room, 9),
                   s.bound_chain, s.armature.name if s.armature else "")
                  # a setting added later counts where it is set, so older compiles stay current
                  + ((round(s.thinning, 9),) if s.thinning else ())).encode())
    return h.hexdigest()[:16]


def info(skin) -> dict | None:
    """The record a compile left on the skin (None if never compiled)."""
    group = skin.get(DATA_KEY)
    if group is None:
        return None
    return {k: group[k] for k in group.keys()}


def is_stale(skin) -> bool:
    rec = info(skin)
    return rec is not None and rec.get("signature") != signature(skin)


def remove_keys(obj, skin=None) -> int:
    """Remove the compiled keys (of one skin, or all) from a mesh, and the Basis odeskin made
    when nothing else is left on it."""
    keys = obj.data.shape_keys if obj.data is not None else None
    if keys is None:
        return 0
    prefix = KEY_PREFIX + (f"{skin.name}:" if skin is not None else "")
    found = [kb for kb in keys.key_blocks if kb.name.startswith(prefix)]
    ad = keys.animation_data
    for kb in found:
        if ad is not None:
            fc = ad.drivers.find(f'key_blocks["{kb.name}"].value')
            if fc is not None:
                ad.drivers.remove(fc)
        obj.shape_key_remove(kb)
    keys = obj.data.shape_keys
    if keys is not None and len(keys.key_blocks) == 1 and keys.reference_key.name == BASIS_NAME:
        obj.shape_key_remove(keys.key_blocks[0])
    return len(found)


# ----------------------------------------------------------------- playback
def _switch(skin, obj, live_on: bool):
    keys = obj.data.shape_keys
    prefix = f"{KEY_PREFIX}{skin.name}:"
    if keys is not None:
        for kb in keys.key_blocks:
            if kb.name.startswith(prefix):
                kb.mute = live_on
    if obj is skin:
        mod = obj.modifiers.get(ARMATURE_MOD)
        if mod is not None:
            mod.show_viewport = mod.show_render = not live_on
    else:
        mod = obj.modifiers.get(drive.names(skin))
        if mod is not None:
            mod.show_viewport = mod.show_render = live_on


_quiet = {"on": False}


def _set_quietly(settings, mode):
    """Set the Playback setting without its update running set_playback again."""
    if settings.playback != mode:
        _quiet["on"] = True
        try:
            settings.playback = mode
        finally:
            _quiet["on"] = False


def playback_update(settings) -> None:
    """The Playback setting's update: switch, or say why not and stay live."""
    if _quiet["on"] or not settings.is_bound:
        return
    skin = settings.id_data
    try:
        set_playback(skin, settings.playback)
        settings.status = ("Compiled playback (native shape keys and drivers)" if settings.playback == "COMPILED"
                           else "Live playback")
    except InputError as e:
        _set_quietly(settings, "LIVE")
        settings.status = f"Error: {e}"


def set_playback(skin, mode: str) -> None:
    """Switch a skin between its live solve and its compiled data (no rebinding either way)."""
    rec = info(skin)
    if mode == "COMPILED" and rec is None:
        raise InputError(f"'{skin.name}' is not compiled yet: press Compile")
    if rec is not None:
        obj = bpy.data.objects.get(rec.get("target", ""))
        if obj is None:
            raise InputError(f"the mesh '{rec.get('target')}' the compile of '{skin.name}' was written to is gone: compile again")
        _switch(skin, obj, mode == "LIVE")
        if mode == "COMPILED" and obj is skin:
            keys = obj.data.shape_keys
            if keys is not None:
                adapter.write_block(keys.reference_key, _rest_skin(skin, live.evaluator(skin)))
    s = skin.odeskin
    _set_quietly(s, mode)
    registry.forget_skins()
    if mode == "LIVE":
        try:
            live.evaluate(skin, bpy.context.evaluated_depsgraph_get())
        except InputError as e:
            s.status = f"Error: {e}"


def _rest_skin(skin, ev) -> np.ndarray:
    """The skin at its rest pose, in the skin object's space."""
    rest = ev.rig.rest_pose
    mw = np.array(skin.matrix_world)
    pose = np.linalg.inv(mw) @ rest
    return np.asarray(ev.evaluate(pose, live.stiffness(skin.odeskin)), float).reshape(-1, 3)


def uncompile(skin) -> int:
    """Drop a skin's compiled data and go back to live playback."""
    rec = info(skin)
    if rec is None:
        return 0
    obj = bpy.data.objects.get(rec.get("target", ""))
    n = 0
    if obj is not None:
        _switch(skin, obj, True)
        n = remove_keys(obj, skin)
        if obj is skin:
            mod = obj.modifiers.get(ARMATURE_MOD)
            if mod is not None:
                obj.modifiers.remove(mod)
    del skin[DATA_KEY]
    _set_quietly(skin.odeskin, "LIVE")
    registry.forget_skins()
    return n
