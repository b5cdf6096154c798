"""The main job: render each sample blend's animation headless, plus a labelled contact sheet.

    python tools/render_samples.py [--out out] [--samples fingers ...] [--step 1]

For users with a Blender program, the same frames come from
    blender -b sample_blends/<name>.blend -o //out/<name>/frame_#### -a
(with odeskin installed and enabled).
"""
from __future__ import annotations

import argparse
import contextlib
import os
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import bpy  # noqa: E402

SAMPLES = ("fingers", "horse_front_leg", "horse_rear_leg", "human")


def enable_addon():
    if not hasattr(bpy.types, "ODESKIN_OT_bind"):
        import odeskin
        odeskin.register()


def read_png(path):
    img = bpy.data.images.load(str(path), check_existing=False)
    w, h, ch = img.size[0], img.size[1], img.channels
    px = np.empty(w * h * ch, dtype=np.float32)
    img.pixels.foreach_get(px)
    bpy.data.images.remove(img)
    return px.reshape(h, w, ch)


def write_png(path, px):
    h, w, _ = px.shape
    img = bpy.data.images.new(Path(path).stem, w, h, alpha=True)
    img.pixels.foreach_set(np.ascontiguousarray(px, dtype=np.float32).reshape(-1))
    img.filepath_raw = str(path)
    img.file_format = "PNG"
    img.save()
    bpy.data.images.remove(img)


def join_panels(panels, gap=6):
    """Images of one height side by side, a white gap between them."""
    white = np.ones((max(p.shape[0] for p in panels), gap, 4), dtype=np.float32)
    row = [panels[0]]
    for p in panels[1:]:
        row += [white, p]
    return np.concatenate(row, axis=1)


def sheet_panels(scene):
    text = scene.get("odeskin_sheet", "")
    out = []
    for item in filter(None, text.split(";")):
        f, label = item.split("=", 1)
        out.append((int(f), label))
    return out or [(scene.frame_start, "(a) start"), (scene.frame_end, "(b) end")]


BONE_COLOR = (0.85, 0.12, 0.10, 1.0)


def bone_sticks(scene):
    """A temporary mesh of square sticks along every posed bone (renders do not draw
    armatures), in world space; returns the object."""
    dg = bpy.context.evaluated_depsgraph_get()
    verts, faces = [], []
    for arm in (o for o in scene.objects if o.type == "ARMATURE"):
        ev = arm.evaluated_get(dg)
        mw = np.array(ev.matrix_world)
        for pb in ev.pose.bones:
            m = mw @ np.array(pb.matrix)
            x, y, z, head = m[:3, 0], m[:3, 1], m[:3, 2], m[:3, 3]
            length = pb.length * np.linalg.norm(y)
            y = y / np.linalg.norm(y)
            r = 0.06 * length
            x, z = x / np.linalg.norm(x) * r, z / np.linalg.norm(z) * r
            base = len(verts)
            for end in (head, head + y * length):
                verts += [end + x + z, end - x + z, end - x - z, end + x - z]
            faces += [(base + a, base + b, base + 4 + b, base + 4 + a)
                      for a, b in ((0, 1), (1, 2), (2, 3), (3, 0))]
            faces += [(base + 3, base + 2, base + 1, base), (base + 4, base + 5, base + 6, base + 7)]
    me = bpy.data.meshes.new("odeskin bones")
    me.from_pydata([tuple(v) for v in verts], [], faces)
    ob = bpy.data.objects.new("odeskin bones", me)
    ob.color = BONE_COLOR
    scene.collection.objects.link(ob)
    return ob


def render_bones_panel(scene, frame, path):
    """The pose at `frame` with the bones drawn inside the see-through skin."""
    scene.frame_set(frame)
    sh = scene.display.shading
    saved = sh.color_type, sh.show_xray, sh.xray_alpha
    sticks = bone_sticks(scene)
    colors = {}
    try:
        for ob in scene.objects:
            if ob.type == "MESH" and ob is not sticks:
                colors[ob.name] = tuple(ob.color)
                ob.color = tuple(sh.single_color) + (1.0,)
        sh.color_type, sh.show_xray, sh.xray_alpha = "OBJECT", True, 0.55
        scene.render.filepath = str(path)
        bpy.ops.render.render(write_still=True)
    finally:
        sh.color_type, sh.show_xray, sh.xray_alpha = saved
        for name, c in colors.items():
            bpy.data.objects[name].color = c
        me = sticks.data
        bpy.data.objects.remove(sticks)
        bpy.data.meshes.remove(me)


def render_sample(name, out_dir, step=1, log=print):
    blend = ROOT / "sample_blends" / f"{name}.blend"
    bpy.ops.wm.open_mainfile(filepath=str(blend))
    enable_addon()
    scene = bpy.context.scene
    r = scene.render
    folder = Path(out_dir) / name
    folder.mkdir(parents=True, exist_ok=True)
    frames = list(range(scene.frame_start, scene.frame_end + 1, step))
    r.use_stamp = False
    t0 = time.perf_counter()
    for f in frames:
        scene.frame_set(f)
        r.filepath = str(folder / f"frame_{f:04d}.png")
        bpy.ops.render.render(write_still=True)
    log(f"[{name}] frames {frames[0]}-{frames[-1]}{f' every {step}' if step > 1 else ''}: "
        f"{len(frames)} images in {folder} ({time.perf_counter() - t0:.1f} s)")
    panels = []
    r.use_stamp = True
    for f, label in sheet_panels(scene):
        scene.frame_set(f)
        r.stamp_note_text = label
        path = folder / f"panel_{f:04d}.png"
        r.filepath = str(path)
        bpy.ops.render.render(write_still=True)
        panels.append(read_png(path))
    last = sheet_panels(scene)[-1][0]
    r.stamp_note_text = f"({chr(ord('a') + len(panels))}) bones, frame {last}"
    path = folder / f"panel_bones_{last:04d}.png"
    render_bones_panel(scene, last, path)
    panels.append(read_png(path))
    r.use_stamp = False
    sheet_path = Path(out_dir) / f"{name}_sheet.png"
    write_png(sheet_path, join_panels(panels))
    log(f"[{name}] contact sheet {sheet_path} ({len(panels)} poses, {time.perf_counter() - t0:.1f} s)")
    return sheet_path


@contextlib.contextmanager
def blender_output_to(path):
    """Send what Blender itself prints (a "Saved:" line per image, its GPU probing) to a log
    file; yields a function that prints to the terminal."""
    sys.stdout.flush()
    sys.stderr.flush()
    saved = os.dup(1), os.dup(2)
    with open(path, "ab") as log:
        os.dup2(log.fileno(), 1)
        os.dup2(log.fileno(), 2)
        try:
            yield lambda text: os.write(saved[0], (text + "\n").encode())
        finally:
            sys.stdout.flush()
            sys.stderr.flush()
            os.dup2(saved[0], 1)
            os.dup2(saved[1], 2)
            os.close(saved[0])
            os.close(saved[1])


def main(argv=None):
    ap = argparse.ArgumentParser(description="Render odeskin's sample blends headless")
    ap.add_argument("out", nargs="?", default=str(ROOT / "out"), help="output folder (default: out/)")
    ap.add_argument("--samples", nargs="*", default=list(SAMPLES), help="which samples")
    ap.add_argument("--step", type=int, default=1, help="render every Nth frame of the animations")
    a = ap.parse_args(argv)
    Path(a.out).mkdir(parents=True, exist_ok=True)
    log_path = Path(a.out) / "render.log"
    log_path.write_bytes(b"")
    for n in a.samples:
        print(f"odeskin: rendering {n}; with a Blender program: "
              f"blender -b sample_blends/{n}.blend -o //../{Path(a.out).name}/{n}/frame_#### -a", flush=True)
        with blender_output_to(log_path) as say:
            render_sample(n, a.out, a.step, log=say)
    print(f"odeskin: done, images in {a.out}; Blender's own output is in {log_path}. Headless, "
          "Blender reports that it found no Vulkan device and retries EGL configurations before "
          "it renders with software OpenGL: those lines are expected and harmless.")


if __name__ == "__main__":
    sys.path.insert(0, str(ROOT / "tools"))
    from bpy_main import run_main
    run_main(main)
