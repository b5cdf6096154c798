"""odeskin: skeleton-driven skin from ODE-solved curves and time-varying force fields."""

if "bpy" in locals():  # Reload Scripts
    import importlib
    for _m in (core, adapter, props, skin, operators, handlers, ui):  # noqa: F821
        importlib.reload(_m)

import bpy  # noqa: E402

from . import core, adapter, props, skin, operators, handlers, ui  # noqa: E402

_modules = (props, operators, ui, handlers)


def register():
    for m in _modules:
        m.register()


def unregister():
    for m in reversed(_modules):
        m.unregister()
