"""The modifier-like part: rebuild every live skin on frame changes and while posing.

Handlers are persistent (they survive file loads), hold no references to Blender
data across calls, never raise, and guard against re-entry.
"""
import functools
import time

import bpy
from bpy.app.handlers import persistent

from . import adapter, live, predict, props, registry

_busy = False
# time spent in the skin handlers since the caller last reset it (ms), and their calls
stats = {"ms": 0.0, "calls": 0}


def _moved(ob, names) -> bool:
    """The object or one of its parents is among `names`."""
    depth = 0
    while ob is not None and depth < 64:
        if ob.name in names:
            return True
        ob, depth = ob.parent, depth + 1
    return False


def _run(scene, depsgraph, only_armatures=None, written_ahead=False, moved=frozenset(), in_frame=False):
    """Rebuild the scene's live skins (only those whose armature is in `only_armatures`, or
    that moved with their object or a parent, when given)."""
    global _busy
    if _busy or scene is None or depsgraph is None:
        return
    _busy = True
    try:
        for ob in registry.skins_in(scene, in_frame):
            try:
                if not ob.odeskin.live:
                    continue
                arm = ob.odeskin.armature
                if only_armatures is not None and (arm is None or arm.name not in only_armatures) \
                        and not _moved(ob, moved):
                    continue
            except ReferenceError:
                continue
            if written_ahead and _confirmed(ob, scene, depsgraph):
                continue
            live.evaluate_safely(ob, depsgraph)
    except Exception as e:  # never raise from a handler
        print(f"odeskin: skipped a frame update: {e}")
    finally:
        _busy = False


def _confirmed(ob, scene, depsgraph) -> bool:
    try:
        return live.confirm(ob, scene, depsgraph)
    except Exception:
        return False


def _timed(fn):
    """Count a handler's calls and time (in `stats`, for the speed bench's breakdown)."""
    @functools.wraps(fn)
    def timed(*args):
        t0 = time.perf_counter()
        try:
            return fn(*args)
        finally:
            stats["ms"] += (time.perf_counter() - t0) * 1000
            stats["calls"] += 1
    return timed


@persistent
@_timed
def on_frame_change_pre(scene, *_args):
    """Skins whose pose the action alone decides are written before the frame's evaluation."""
    global _busy
    if _busy or scene is None:
        return
    _busy = True
    try:
        predict.clear_frame()
        for ob in registry.skins_in(scene, in_frame=True):
            try:
                if ob.odeskin.live:
                    live.write_ahead(ob, scene)
            except Exception:  # the frame's evaluation and the post handler take over
                pass
    except Exception:
        pass
    finally:
        _busy = False


@persistent
@_timed
def on_frame_change_post(scene, depsgraph=None):
    if not _busy:
        try:
            registry.collections_changed(depsgraph)  # a skin linked in since the last frame
        except Exception:
            registry.forget_skins()
    _run(scene, depsgraph, written_ahead=True, in_frame=True)


@persistent
@_timed
def on_depsgraph_update_post(scene, depsgraph=None):
    if _busy or depsgraph is None:
        return
    try:
        every = list(depsgraph.updates)
        if any(isinstance(u.id, bpy.types.Collection) for u in every):
            registry.forget_skins()  # objects linked or unlinked: which skins are in the scene
        updates = [u for u in every if isinstance(u.id, bpy.types.Object)]
        objects = [u.id.original for u in updates]
        names = {o.name for o in objects if o.type == "ARMATURE"}
        # a skin moved with its object or a parent is put back on the skeleton at once
        moved = {u.id.original.name for u in updates if u.is_updated_transform}
        registry.notice_skins(o for o in objects if o.type == "MESH")
        if objects:
            live.recheck_all()  # a constraint, driver or parent may have come or gone
    except Exception:
        return
    if names or moved:
        _run(scene, depsgraph, names, moved=moved)


def clear_cache() -> None:
    live.clear()
    registry.forget_skins()


@persistent
def on_load_post(*_args):
    clear_cache()
    try:  # settings saved under older names
        for owner in (*bpy.data.scenes, *(o for o in bpy.data.objects if o.library is None)):
            props.migrate(owner)
    except Exception as e:  # never raise from a handler
        print(f"odeskin: could not update settings saved by an older version: {e}")
    try:  # skins saved before they had their shape key get it now, not in a render's frame
        for ob in registry.skins_in(bpy.context.scene) if bpy.context.scene else ():
            if ob.odeskin.live and ob.data.shape_keys is None and not ob.data.is_editmode \
                    and registry.linked_library(ob) is None:
                adapter.ensure_live_block(ob)
    except Exception as e:
        print(f"odeskin: could not give the skins their shape key: {e}")
    registry.forget_skins()


@persistent
def on_undo_redo(*_args):
    registry.forget_skins()


@persistent
def on_render_init(scene, *_args):
    try:
        if registry.skins_in(scene) and not scene.render.use_lock_interface:
            print("odeskin: Render > Lock Interface is off; the skin is rebuilt during the render, "
                  "turn it on to keep the viewport from drawing while it changes")
    except Exception:
        pass


_HANDLERS = (
    ("frame_change_pre", on_frame_change_pre),
    ("frame_change_post", on_frame_change_post),
    ("depsgraph_update_post", on_depsgraph_update_post),
    ("load_post", on_load_post),
    ("undo_post", on_undo_redo),
    ("redo_post", on_undo_redo),
    ("render_init", on_render_init),
)


def _remove_all():
    for attr, fn in _HANDLERS:
        lst = getattr(bpy.app.handlers, attr)
        for h in list(lst):
            if getattr(h, "__name__", None) == fn.__name__ and getattr(h, "__module__", "").endswith(".handlers"):
                lst.remove(h)


def register():
    _remove_all()
    for attr, fn in _HANDLERS:
        getattr(bpy.app.handlers, attr).append(fn)


def unregister():
    _remove_all()
    clear_cache()
