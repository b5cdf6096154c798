"""Write docs/settings.md from the settings and operators the add-on registers (their names,
tooltips and defaults as the code defines them), so the page cannot drift from the code.

    .venv/bin/python tools/settings_doc.py
"""
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tools"))

import bpy  # noqa: E402

# the unit of each setting with one (the tooltip says what it does; the code, its default)
UNITS = {
    "pose_frame": "frame", "frame": "frame", "frame_start": "frame", "frame_end": "frame",
    "extrapolation_limit": "multiple of the pose shape's bend",
    "youngs_modulus": "Pa", "thickness": "m", "poisson_ratio": "none (0 to 0.5)", "rigidity": "N m",
    "subdivisions": "rings per ring interval", "blend_width": "share of the patch",
    "joint_reach": "limb radii", "crease_room": "m", "fade_root": "limb radii", "fade_tip": "limb radii",
    "rings": "rings", "points": "points per ring", "threshold": "weight (0 to 1)",
    "swing_limit": "degrees", "twist_limit": "degrees", "swing_step": "degrees",
    "directions": "swing directions", "samples": "poses", "index": "list position",
}
INTRO = """# Settings

This page is for looking up what every setting of the ODE Skin panel and every odeskin operator does, its unit and its
default. The panel is in the 3D View's sidebar (N), tab *ODE Skin*; every setting is also a
Python property, `bpy.data.objects["Arm.skin"].odeskin.<name>` on a skin and
`bpy.context.scene.odeskin.<name>` for the next bind, and every operator runs from a script as
`bpy.ops.odeskin.<name>(...)`. This page is written from the code by `tools/settings_doc.py`;
`tests/blender/test_docs.py` fails when it falls behind.

Settings marked *bind* are read when the skin is bound (or Rebuilt); the others change a bound
skin at once.
"""
BIND_TIME = {"armature", "root_bone", "tip_bone", "bones", "curve", "model", "formulation",
             "pose_shape_curve", "pose_shape_key", "pose_frame", "more_pose_shapes",
             "extrapolation_limit", "blend_width", "joint_reach"}


def _default(p):
    if p.type == "POINTER":
        return "none"
    if p.type == "COLLECTION":
        return "empty"
    if p.type == "ENUM" and p.identifier == "model":  # the menu comes from the force-model table
        from odeskin.core import forces
        return forces.LINEAR.name
    if p.type == "ENUM":
        if p.is_enum_flag:
            return ", ".join(sorted(p.default_flag)) or "none"
        items = {i.identifier: i.name for i in p.enum_items}
        return items.get(p.default, "the first") if p.default else "the first"
    if p.type == "STRING":
        return f"`{p.default}`" if p.default else "empty"
    if p.type == "BOOLEAN":
        return "on" if p.default else "off"
    if p.type == "FLOAT":
        return f"{p.default:.6g}"
    return str(p.default)


def _choices(p):
    if p.type == "ENUM" and p.identifier == "model":
        from odeskin.core import forces
        return " Choices: " + "; ".join(f"*{m.name}* (`{m.id}`)" for m in forces.models()) + "."
    if p.type != "ENUM" or p.is_enum_flag:
        return ""
    try:
        items = list(p.enum_items)
    except Exception:
        return ""
    return " Choices: " + "; ".join(f"*{i.name}* (`{i.identifier}`)" for i in items) + "." if items else ""


def _row(p, bind=None):
    desc = (p.description or "").replace("|", "/").replace("\n", " ") + _choices(p)
    when = "" if bind is None else (" *bind*" if p.identifier in bind else "")
    return f"| {p.name}{when} | `{p.identifier}` | {desc} | {UNITS.get(p.identifier, '')} | {_default(p)} |"


HEAD = "| setting | Python name | what it does | unit | default |\n| --- | --- | --- | --- | --- |"


def settings_properties():
    pg = bpy.types.Object.bl_rna.properties["odeskin"].fixed_type
    return [p for p in pg.properties if p.identifier not in ("rna_type", "name") and not p.is_hidden]


def pose_shape_properties():
    item = bpy.types.Object.bl_rna.properties["odeskin"].fixed_type.properties["more_pose_shapes"].fixed_type
    return [p for p in item.properties if p.identifier not in ("rna_type", "name")]


def operators():
    out = []
    for name in sorted(dir(bpy.types)):
        if name.startswith("ODESKIN_OT_"):
            cls = getattr(bpy.types, name)
            op = cls.bl_rna.identifier  # ODESKIN_OT_bind
            idname = "odeskin." + op[len("ODESKIN_OT_"):]
            rna = getattr(bpy.ops.odeskin, op[len("ODESKIN_OT_"):]).get_rna_type()
            props = [p for p in rna.properties if p.identifier != "rna_type"]
            out.append((idname, rna.name, rna.description, props))
    return out


def text() -> str:
    lines = [INTRO, "## Skin settings", "", HEAD]
    lines += [_row(p, BIND_TIME) for p in settings_properties()]
    lines += ["", "## Each further pose shape (Several Poses)", "", HEAD]
    lines += [_row(p) for p in pose_shape_properties()]
    lines += ["", "## Operators", ""]
    for idname, label, desc, props in operators():
        lines += [f"### {label} (`{idname}`)", "", desc.strip().rstrip(".") + ".", ""]
        if props:
            lines += [HEAD] + [_row(p) for p in props] + [""]
        else:
            lines += ["No settings.", ""]
    return "\n".join(lines).rstrip() + "\n"


def main():
    from samples import enable_addon
    bpy.ops.wm.read_homefile(use_empty=True)
    enable_addon()
    (ROOT / "docs" / "settings.md").write_text(text())
    print("wrote docs/settings.md")


if __name__ == "__main__":
    from bpy_main import run_main
    run_main(main)
