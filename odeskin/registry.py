"""Which objects are skins: the file's bound skins, listed without visiting every object per frame."""
from __future__ import annotations

import bpy

# names of the file's local skins, and len(bpy.data.objects) when they were listed
_index = {"count": -1, "names": ()}


def is_skin(obj) -> bool:
    """A mesh bound by odeskin (local or linked from a library)."""
    return obj is not None and obj.type == "MESH" and obj.odeskin.is_bound


def linked_library(obj):
    """The library a skin or its mesh is linked from (read-only data), or None."""
    mesh = obj.data
    return obj.library or (mesh.library if mesh is not None else None)


def forget_skins() -> None:
    """Make the next skins_in() list the file's skins again (after bind, unbind, undo, load)."""
    _index["count"] = -1


def notice_skins(objects) -> None:
    """Objects the depsgraph reports as updated: a skin not listed yet (a copy, an append)
    makes the next skins_in() list the skins again."""
    listed = _index["names"]
    if any(is_skin(o) and o.name not in listed for o in objects):
        forget_skins()


def object_count() -> int:
    """len(bpy.data.objects) as skins_in() last saw it (a guess of the scene's size)."""
    return max(_index["count"], 0)


def skins_in(scene):
    """The bound skins of a scene, without visiting every object of the file each frame:
    the list of skin names is redone only when objects were added or removed, a listed
    skin is gone or renamed, or after a bind, unbind, undo or load."""
    objects = bpy.data.objects
    for attempt in (0, 1):
        if attempt or _index["count"] != len(objects):
            _index["names"] = tuple(o.name for o in objects if o.library is None and is_skin(o))
            _index["count"] = len(objects)
        found, stale = [], False
        for name in _index["names"]:
            ob = objects.get(name)
            if ob is None or not is_skin(ob):
                stale = True
                break
            if scene.objects.get(name) == ob:
                found.append(ob)
        if not stale:
            return found
    return found
