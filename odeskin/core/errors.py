"""What the core raises for input that cannot be bound or evaluated (messages are for users)."""


class LayoutError(ValueError):
    """The rings and bones cannot be laid out as patches."""


class RigError(ValueError):
    """A rig cannot be bound or evaluated with this input."""
