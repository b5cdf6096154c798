"""The force field on screen: arrows along the curves in the viewport (a draw handler), and
its magnitude as a colour attribute on the skin that any render engine can show."""
from __future__ import annotations

import bpy
import numpy as np

ATTRIBUTE = "odeskin_force"  # the skin's colour attribute: |F| from blue (0) to red (largest)
ARROW_SHARE = 0.25           # the longest arrow is this share of the limb's size

# skin name -> (starts, ends) of the arrow lines in world space, made at the skin's last write
_arrows: dict = {}
_handle = None


def clear(name: str | None = None) -> None:
    if name is None:
        _arrows.clear()
    else:
        _arrows.pop(name, None)


def heat(t: np.ndarray) -> np.ndarray:
    """RGBA colours for shares t in [0, 1]: blue to red."""
    t = np.clip(t, 0.0, 1.0)
    return np.stack([t, np.zeros_like(t), 1.0 - t, np.ones_like(t)], axis=-1).astype(np.float32)


def arrow_segments(points, forces, size) -> tuple[np.ndarray, np.ndarray]:
    """Arrows (shaft and a two-line head) for forces at points, all (n, 3): the longest
    ARROW_SHARE x size long. Returns line starts and ends (3 n, 3)."""
    P = np.asarray(points, float).reshape(-1, 3)
    F = np.asarray(forces, float).reshape(-1, 3)
    big = np.linalg.norm(F, axis=1).max() if len(F) else 0.0
    V = F * (ARROW_SHARE * size / big if big > 0 else 0.0)
    tip = P + V
    side = np.cross(V, np.where(np.abs(V[:, :1]) < 0.9 * np.linalg.norm(V, axis=1, keepdims=True),
                                [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]]))
    side *= 0.1 / np.maximum(np.linalg.norm(side, axis=1, keepdims=True), 1e-300) \
        * np.linalg.norm(V, axis=1, keepdims=True)
    back = tip - 0.2 * V
    starts = np.concatenate([P, tip, tip])
    ends = np.concatenate([tip, back + side, back - side])
    return starts, ends


def show(skin, ev, pose, points) -> None:
    """After a write: the skin's force colours and its arrows (skin `points` (rows, M, 3) and
    `pose` in the skin object's space)."""
    F = ev.row_forces(pose)
    mag = np.linalg.norm(F, axis=2).reshape(-1)
    mesh = skin.data
    attr = mesh.color_attributes.get(ATTRIBUTE)
    if attr is None or attr.domain != "POINT" or attr.data_type != "FLOAT_COLOR":
        if attr is not None:
            mesh.color_attributes.remove(attr)
        attr = mesh.color_attributes.new(ATTRIBUTE, "FLOAT_COLOR", "POINT")
    mesh.color_attributes.active_color = attr
    attr.data.foreach_set("color", heat(mag / max(mag.max(), 1e-300)).reshape(-1))
    rows = ev.sampling.ring_rows
    mw = np.array(skin.matrix_world)
    P = np.asarray(points, float)[rows].reshape(-1, 3) @ mw[:3, :3].T + mw[:3, 3]
    Fw = F[rows].reshape(-1, 3) @ mw[:3, :3].T
    size = float(np.ptp(P, axis=0).max())
    _arrows[skin.name] = arrow_segments(P, Fw, size)


def hide(skin) -> None:
    """Forces off: remove the colour attribute and the arrows."""
    clear(skin.name)
    mesh = skin.data
    if mesh is not None and ATTRIBUTE in mesh.color_attributes:
        mesh.color_attributes.remove(mesh.color_attributes[ATTRIBUTE])


def _draw():
    try:
        if not _arrows:
            return
        import gpu
        from gpu_extras.batch import batch_for_shader
        shader = gpu.shader.from_builtin("UNIFORM_COLOR")
        objects = bpy.data.objects
        for name, (starts, ends) in list(_arrows.items()):
            ob = objects.get(name)
            if ob is None or not ob.odeskin.show_forces or not ob.visible_get():
                continue
            coords = np.empty((2 * len(starts), 3), np.float32)
            coords[0::2], coords[1::2] = starts, ends
            batch = batch_for_shader(shader, "LINES", {"pos": coords})
            shader.uniform_float("color", (1.0, 0.85, 0.1, 1.0))
            batch.draw(shader)
    except Exception:  # a draw handler must never raise
        pass


def register():
    global _handle
    if _handle is None:
        _handle = bpy.types.SpaceView3D.draw_handler_add(_draw, (), "WINDOW", "POST_VIEW")


def unregister():
    global _handle
    if _handle is not None:
        bpy.types.SpaceView3D.draw_handler_remove(_handle, "WINDOW")
        _handle = None
    clear()
