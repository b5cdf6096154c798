"""odeskin: skeleton-driven skin from ODE-solved curves and time-varying force fields.

`odeskin.core` is pure numpy and imports without Blender; the Blender side is
imported when the add-on registers.
"""
import importlib
import sys

# Blender-side modules in dependency order (core first), for registering and reloading.
_SUBMODULES = ("core.errors", "core.transforms", "core.beam", "core.patches", "core.grid",
               "core.joints", "core.forces", "core.rig", "core.evaluate", "core.compiled", "core",
               "errors", "adapter", "display", "registry", "predict", "live", "props", "skin", "bake", "drive", "playback", "compiled",
               "operators", "ui", "handlers")
_REGISTERED = ("props", "operators", "ui", "display", "handlers")


def reload_submodules():
    """Reload already-imported submodules (Blender's Reload Scripts, add-on refresh)."""
    for name in _SUBMODULES:
        mod = sys.modules.get(f"{__name__}.{name}")
        if mod is not None:
            importlib.reload(mod)


def _modules():
    return [importlib.import_module(f"{__name__}.{name}") for name in _REGISTERED]


def register():
    for m in _modules():
        m.register()


def unregister():
    for m in reversed(_modules()):
        m.unregister()
