"""Validate and build the extension zip with Blender's own builder (from the bpy wheel).

    python tools/build.py            # -> dist/odeskin-<version>.zip
    python tools/build.py --validate # validate only
"""
from __future__ import annotations

import argparse
import subprocess
import sys
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def blender_scripts() -> Path:
    import importlib.util
    spec = importlib.util.find_spec("bpy")
    if spec is None or not spec.submodule_search_locations:
        raise SystemExit("bpy is not installed in this Python: run ./run test or ./run render first")
    base = Path(list(spec.submodule_search_locations)[0])
    versions = sorted(p for p in base.iterdir() if p.is_dir() and p.name[:1].isdigit())
    return versions[-1] / "scripts"


def _cli(*args: str) -> None:
    s = blender_scripts()
    cmd = [sys.executable, str(s / "addons_core/bl_pkg/cli/blender_ext.py"), *args,
           "--valid-tags", str(s / "modules/_bpy_internal/extensions/tags.py")]
    subprocess.run(cmd, check=True, cwd=ROOT)


def validate() -> None:
    _cli("validate", str(ROOT))


def build(out_dir: Path | None = None) -> Path:
    out_dir = Path(out_dir or ROOT / "dist")
    out_dir.mkdir(parents=True, exist_ok=True)
    version = tomllib.loads((ROOT / "blender_manifest.toml").read_text())["version"]
    zip_path = out_dir / f"odeskin-{version}.zip"
    if zip_path.exists():
        zip_path.unlink()
    _cli("build", "--source-dir", str(ROOT), "--output-dir", str(out_dir))
    return zip_path


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--validate", action="store_true", help="validate the manifest only")
    ap.add_argument("--output-dir", default=None, help="where to write the zip (default: dist/)")
    a = ap.parse_args()
    validate()
    if not a.validate:
        print(build(a.output_dir))
