"""Errors the user can fix: raised by the Blender side, shown in reports and the panel."""


class InputError(ValueError):
    """Input the user can fix; the message is shown in reports and the panel."""
