"""Baking a skin into shape keys, so a file plays and renders without odeskin."""
from __future__ import annotations

from . import adapter, live
from .errors import InputError


def clear_bake(skin) -> int:
    """Remove baked shape keys; returns how many were removed."""
    return adapter.remove_shape_keys(skin, live.BAKE_PREFIX)


def bake(context, skin, frame_start: int, frame_end: int, progress=None) -> int:
    """Bake the skin over a frame range into shape keys (one per frame, keyed on and off),
    so the file plays and renders without odeskin. Live update is turned off."""
    if frame_end < frame_start:
        raise InputError("the bake's end frame is before its start frame")
    if skin.odeskin.playback == "COMPILED":
        raise InputError(f"'{skin.name}' is compiled: set its Playback to Live to bake the live skin")
    scene = context.scene
    frame, subframe = scene.frame_current, scene.frame_subframe
    s = skin.odeskin
    clear_bake(skin)
    mesh = skin.data
    frames = list(range(frame_start, frame_end + 1))
    shots = []
    try:
        for i, f in enumerate(frames):
            scene.frame_set(f)
            live.evaluate(skin, context.evaluated_depsgraph_get())
            shots.append(adapter.read_positions(mesh).reshape(-1))
            if progress is not None:
                progress(0.8 * (i + 1) / len(frames), f"baking frame {f} ({i + 1}/{len(frames)})")
    finally:
        scene.frame_set(frame, subframe=subframe)
    if mesh.shape_keys is None:
        skin.shape_key_add(name="Basis", from_mix=False)
    keys = mesh.shape_keys
    for i, (f, co) in enumerate(zip(frames, shots)):
        kb = skin.shape_key_add(name=f"{live.BAKE_PREFIX}{f:04d}", from_mix=False)
        adapter.write_block(kb, co)
        path = f'key_blocks["{kb.name}"].value'
        for at, value in ((f - 1, 0.0), (f, 1.0), (f + 1, 0.0)):
            kb.value = value
            keys.keyframe_insert(path, frame=at)
        if progress is not None:
            progress(0.8 + 0.2 * (i + 1) / len(frames), f"keying frame {f}")
    s.live = False
    s.status = f"Baked frames {frame_start}-{frame_end} to shape keys (live update off)"
    return len(frames)
