"""The extension package: validator, zip contents, install, enable/disable/reload cycles."""
import subprocess
import sys
import zipfile

import addon_utils
import bpy

from conftest import MODULE, ROOT, build_tool

TYPES = ("ODESKIN_OT_bind", "ODESKIN_OT_unbind", "ODESKIN_OT_rebuild", "ODESKIN_OT_bake",
         "ODESKIN_OT_add_pose_shape", "ODESKIN_OT_rings_from_mesh", "ODESKIN_OT_drive_mesh",
         "ODESKIN_OT_remove_pose_shape", "ODESKIN_OT_stiffness_preset", "VIEW3D_PT_odeskin", "ODESKIN_PG_rig", "ODESKIN_PG_pose_shape")


def _property_group_registered(name):
    return any(c.__name__ == name and getattr(c, "is_registered", False)
               for c in bpy.types.PropertyGroup.__subclasses__())
HANDLER_LISTS = ("frame_change_pre", "frame_change_post", "depsgraph_update_post", "load_post",
                 "undo_post", "redo_post", "render_init")


def test_manifest_passes_official_validator():
    s = build_tool.blender_scripts()
    p = subprocess.run([sys.executable, str(s / "addons_core/bl_pkg/cli/blender_ext.py"), "validate",
                        str(ROOT), "--valid-tags", str(s / "modules/_bpy_internal/extensions/tags.py")],
                       capture_output=True, text=True)
    assert p.returncode == 0, p.stdout + p.stderr
    import tomllib
    m = tomllib.loads((ROOT / "blender_manifest.toml").read_text())
    assert m["id"] == "odeskin" and m["schema_version"] == "1.0.0"
    assert all(l.startswith("SPDX:") for l in m["license"])
    # the oldest Blender the suite runs on in CI (bpy 4.5 LTS and 5.3)
    assert m["blender_version_min"] == "4.5.0"
    assert bpy.app.version >= (4, 5, 0)


def test_zip_holds_the_addon_and_nothing_else(zip_path):
    assert zip_path.name.startswith("odeskin-") and zip_path.exists()
    names = zipfile.ZipFile(zip_path).namelist()
    assert "blender_manifest.toml" in names and "__init__.py" in names
    for must in ("odeskin/__init__.py", "odeskin/core/beam.py", "odeskin/core/rig.py",
                 "odeskin/operators.py", "odeskin/handlers.py", "odeskin/ui.py"):
        assert must in names
    bad = [n for n in names if n.startswith(("tests/", "sample_blends/", "bench/", "tools/", "dist/",
                                             ".git", ".ci/", ".venv"))
           or "__pycache__" in n or n.endswith((".pyc", ".blend", ".blend1", ".zip"))]
    assert not bad, bad
    # the add-on's own modules and nothing the tests or benchmarks use
    sources = {f"odeskin/{f.relative_to(ROOT / 'odeskin').as_posix()}" for f in (ROOT / "odeskin").rglob("*.py")}
    assert {n for n in names if n.startswith("odeskin/") and n.endswith(".py")} == sources
    assert not [n for n in names if n.endswith(("demo.py", "metrics.py", "limbs.py"))], names
    # everything in the zip is code or the manifest
    assert all(n.endswith((".py", ".toml")) for n in names), names


def _registered():
    # operators and panels are looked up in bpy.types; property groups are not listed there
    return [t for t in TYPES if hasattr(bpy.types, t) or _property_group_registered(t)]


def _leftovers():
    left = _registered()
    for attr in HANDLER_LISTS:
        for h in getattr(bpy.app.handlers, attr):
            if "odeskin" in getattr(h, "__module__", ""):
                left.append(f"handler {attr}:{h.__name__}")
    for owner in (bpy.types.Object, bpy.types.Scene):
        if hasattr(owner, "odeskin"):
            left.append(f"{owner.__name__}.odeskin")
    import sys
    display = sys.modules.get(f"{MODULE}.odeskin.display")
    if display is not None and display._handle is not None:
        left.append("the viewport's force-arrow draw handler")
    return left


def test_installed_enabled_and_clean_after_reload_cycles(addon):
    assert addon == MODULE
    assert _registered() == list(TYPES)
    assert "odeskin" in bpy.types.Object.bl_rna.properties and "odeskin" in bpy.types.Scene.bl_rna.properties
    for attr in ("frame_change_post", "depsgraph_update_post"):
        assert sum("odeskin" in getattr(h, "__module__", "") for h in getattr(bpy.app.handlers, attr)) == 1
    for _ in range(2):
        addon_utils.disable(MODULE, default_set=True)
        assert not _leftovers(), _leftovers()
        addon_utils.enable(MODULE, default_set=True)
        assert _registered() == list(TYPES)
        # reload: disable, re-import, enable
        addon_utils.disable(MODULE, default_set=True)
        addon_utils.enable(MODULE, default_set=True, refresh_handled=False)
        assert _registered() == list(TYPES)
        for attr in ("frame_change_pre", "frame_change_post", "depsgraph_update_post"):
            n = sum("odeskin" in getattr(h, "__module__", "") for h in getattr(bpy.app.handlers, attr))
            assert n == 1, (attr, n)
    addon_utils.disable(MODULE, default_set=True)
    assert not _leftovers(), _leftovers()
    addon_utils.enable(MODULE, default_set=True)
    assert _registered() == list(TYPES)


def test_core_has_no_blender_imports():
    p = subprocess.run([sys.executable, "-c",
                        "import sys, pkgutil, importlib, odeskin.core as c;"
                        "[importlib.import_module('odeskin.core.' + m.name) for m in pkgutil.iter_modules(c.__path__)];"
                        "assert not any(m.split('.')[0] in ('bpy', 'mathutils') for m in sys.modules), "
                        "[m for m in sys.modules if m.startswith(('bpy','mathutils'))]"],
                       cwd=ROOT, capture_output=True, text=True,
                       env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin"})
    assert p.returncode == 0, p.stderr
    for f in (ROOT / "odeskin" / "core").glob("*.py"):
        text = f.read_text()
        assert "import bpy" not in text and "import mathutils" not in text, f


def test_every_property_has_a_tooltip(addon):
    from bl_ext.user_default.odeskin.odeskin import props
    missing = [f"{pg.__name__}.{p.identifier}" for pg in (props.ODESKIN_PG_rig, props.ODESKIN_PG_pose_shape)
               for p in pg.bl_rna.properties if p.identifier not in ("rna_type", "name") and not p.description]
    for op in ("bind", "unbind", "rebuild", "bake", "add_pose_shape", "rings_from_mesh", "drive_mesh",
               "remove_pose_shape", "stiffness_preset"):
        assert getattr(bpy.types, f"ODESKIN_OT_{op}").__doc__, op
        rna = getattr(bpy.ops.odeskin, op).get_rna_type()
        missing += [f"{op}.{p.identifier}" for p in rna.properties
                    if p.identifier != "rna_type" and not p.description]
    assert not missing, missing
    assert bpy.types.VIEW3D_PT_odeskin.bl_category == "ODE Skin"
