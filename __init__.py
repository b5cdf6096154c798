# The extension's entry point: Blender loads the package next to blender_manifest.toml.
if "odeskin" in locals():  # reloaded (Reload Scripts / add-on refresh)
    import importlib
    odeskin = importlib.reload(odeskin)  # noqa: F821
    odeskin.reload_submodules()
from . import odeskin  # noqa: E402


def register():
    odeskin.register()


def unregister():
    odeskin.unregister()
