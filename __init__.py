# The extension's entry point: Blender loads the package next to blender_manifest.toml.
from .odeskin import register, unregister  # noqa: F401
