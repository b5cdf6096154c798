"""odeskin's mathematics: numpy only, no Blender imports."""
from .beam import flexural_rigidity, solve, load_matrix, hermite_basis, green, rest_force
from .layout import LayoutError
from .rig import Rig, Evaluator, RigError, FORMULATIONS, MODELS
from . import demo

__all__ = [
    "flexural_rigidity", "solve", "load_matrix", "hermite_basis", "green", "rest_force",
    "LayoutError", "Rig", "Evaluator", "RigError", "FORMULATIONS", "MODELS", "demo",
]
