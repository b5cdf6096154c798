"""Real Blender (the bpy module) with an isolated user folder and odeskin installed from its zip."""
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
HOME = Path(tempfile.mkdtemp(prefix="odeskin-home-"))
ENV = {
    "HOME": str(HOME),
    "BLENDER_USER_RESOURCES": str(HOME / "blender"),
    "BLENDER_USER_CONFIG": str(HOME / "blender" / "config"),
    "BLENDER_USER_SCRIPTS": str(HOME / "blender" / "scripts"),
    "BLENDER_USER_EXTENSIONS": str(HOME / "blender" / "extensions"),
}
os.environ.update(ENV)  # before bpy is imported: no real user config is touched

import bpy  # noqa: E402
import addon_utils  # noqa: E402

sys.path.insert(0, str(ROOT / "tools"))
sys.path.insert(0, str(Path(__file__).parent))
import build as build_tool  # noqa: E402

MODULE = "bl_ext.user_default.odeskin"


@pytest.fixture(scope="session")
def zip_path(tmp_path_factory):
    return build_tool.build(tmp_path_factory.mktemp("dist"))


@pytest.fixture(scope="session")
def addon(zip_path):
    bpy.ops.wm.read_homefile(use_empty=True)
    res = bpy.ops.extensions.package_install_files(
        filepath=str(zip_path), repo="user_default", enable_on_install=True)
    assert res == {"FINISHED"}
    addon_utils.enable(MODULE, default_set=True)
    assert hasattr(bpy.types, "ODESKIN_OT_bind")
    return MODULE


@pytest.fixture
def scene(addon):
    """An empty scene with the add-on enabled."""
    bpy.ops.wm.read_homefile(use_empty=True)
    if not hasattr(bpy.types, "ODESKIN_OT_bind"):
        addon_utils.enable(MODULE, default_set=True)
    bpy.ops.ed.undo_push(message="empty scene")  # background mode starts without an undo system
    return bpy.context.scene


def run_fresh(script: str, *args, timeout=600) -> dict:
    """Run a script in a new Blender (bpy) process with the add-on enabled; it prints one JSON line."""
    prelude = (
        "import sys, json, bpy, addon_utils\n"
        f"sys.path.insert(0, {str(ROOT)!r}); sys.path.insert(0, {str(Path(__file__).parent)!r})\n"
        f"addon_utils.enable({MODULE!r}, default_set=True)\n"
        "ARGS = sys.argv[1:]\n"
    )
    env = dict(os.environ, **ENV)
    epilogue = "\nimport os as _os; sys.stdout.flush(); sys.stderr.flush(); _os._exit(0)\n"
    p = subprocess.run([sys.executable, "-c", prelude + script + epilogue, *map(str, args)],
                       capture_output=True, text=True, env=env, timeout=timeout)
    assert p.returncode == 0, p.stdout[-3000:] + p.stderr[-3000:]
    lines = [l for l in p.stdout.splitlines() if l.startswith("{")]
    assert lines, p.stdout[-3000:] + p.stderr[-3000:]
    out = json.loads(lines[-1])
    out["_stderr"] = p.stderr
    return out


_EXIT = {"status": 0}


def pytest_sessionfinish(session, exitstatus):
    _EXIT["status"] = int(exitstatus)


def pytest_unconfigure(config):
    # The bpy module's exit handlers can deadlock (seen with bpy 4.5: its delayed-close
    # thread); everything is reported by now, so leave without running them.
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(_EXIT["status"])
