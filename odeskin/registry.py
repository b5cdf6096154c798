"""Which objects are skins: the file's bound skins, listed without visiting every object per frame."""
from __future__ import annotations

import bpy

# The file's local skins (their Python objects: Blender makes a freed object's Python object
# raise ReferenceError, so a deleted skin is noticed without a lookup), those in each scene (by
# the scene's pointer), and len(bpy.data.objects) when they were listed. Looking an object up
# by name visits the file's objects one by one (about 0.5 ms at 10,000): skins_in() does not.
_index = {"count": -1, "skins": (), "scenes": {}, "orphans": frozenset()}


def is_skin(obj) -> bool:
    """A mesh bound by odeskin (local or linked from a library)."""
    return obj is not None and obj.type == "MESH" and obj.odeskin.is_bound


def linked_library(obj):
    """The library a skin or its mesh is linked from (read-only data), or None."""
    mesh = obj.data
    return obj.library or (mesh.library if mesh is not None else None)


def forget_skins() -> None:
    """Make the next skins_in() list the file's skins again (after bind, unbind, undo, load)."""
    _index.update(count=-1, skins=(), scenes={}, orphans=frozenset())


def armature_left_the_scene(skin) -> bool:
    """The skin's armature is in no collection (Delete unlinks it, and the skin keeps it in the
    file): found when the skins are listed, which a change of collections makes happen, so a
    frame pays a set lookup, not a walk over the file's collections."""
    return skin.as_pointer() in _index["orphans"]


def notice_skins(objects) -> None:
    """Objects the depsgraph reports as updated: a skin not listed yet (a copy, an append)
    makes the next skins_in() list the skins again."""
    listed = {o.as_pointer() for o in _alive(_index["skins"])}
    if any(is_skin(o) and o.as_pointer() not in listed for o in objects):
        forget_skins()


def _alive(skins):
    out = []
    for ob in skins:
        try:
            ob.name
        except ReferenceError:
            continue
        out.append(ob)
    return out


def collections_changed(depsgraph) -> None:
    """After an evaluation: a collection changed in it (objects linked into the scene or out
    of it), so the next skins_in() lists the skins again."""
    if depsgraph is None or depsgraph.id_type_updated("COLLECTION"):
        forget_skins()


def object_count() -> int:
    """len(bpy.data.objects) when the skins were last listed (the file's size, near enough)."""
    return _index["count"] if _index["count"] >= 0 else len(bpy.data.objects)


def _list(scene):
    objects = bpy.data.objects
    if _index["count"] < 0:
        _index["skins"] = tuple(o for o in objects if o.library is None and is_skin(o)
                                and o.odeskin.playback != "COMPILED")  # compiled: nothing per frame
        _index["count"] = len(objects)
        _index["orphans"] = frozenset(o.as_pointer() for o in _index["skins"]
                                      if o.odeskin.armature is not None and not o.odeskin.armature.users_collection)
        _index["scenes"] = {}
    key = scene.as_pointer()
    found = _index["scenes"].get(key)
    if found is None:
        members = {o.as_pointer() for o in scene.objects}
        found = _index["scenes"][key] = tuple(o for o in _index["skins"] if o.as_pointer() in members)
    return found


def skins_in(scene, in_frame: bool = False):
    """The bound skins of a scene, without visiting every object of the file each frame.

    The list is redone after a bind, unbind, undo or load, when a listed skin is deleted or
    unbound, when the depsgraph reports a skin it does not hold (a copy, an append: see
    notice_skins) or a collection changed (objects linked or unlinked: see
    collections_changed), and, outside the frame handlers, when objects were added or
    removed. Counting the file's objects visits every one of them (about 40 us at 1,000,
    0.2-0.8 ms at 10,000), so the frame handlers (`in_frame`) do not count them: the frame's
    evaluation says whether a collection changed, and a skin a script links into the scene
    between two frames is found by the handler after that frame's evaluation."""
    if not in_frame and _index["count"] != len(bpy.data.objects):
        forget_skins()
    for attempt in (0, 1):
        if attempt:
            forget_skins()
        found = _list(scene)
        try:
            if all(is_skin(o) for o in found):  # a skin's Playback changing lists them again
                return list(found)
        except ReferenceError:  # a listed skin was deleted
            pass
    return [o for o in _alive(found) if is_skin(o)]


def all_skins():
    """Every bound local skin of the file, compiled ones too (a walk over the objects)."""
    return [o for o in bpy.data.objects if o.library is None and is_skin(o)]
