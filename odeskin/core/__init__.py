"""odeskin's mathematics: numpy only, no Blender imports."""
from . import forces
from .beam import flexural_rigidity, solve, load_matrix, hermite_basis, green, rest_force
from .errors import LayoutError, RigError
from .evaluate import Evaluator
from .joints import FORMULATIONS
from .rig import Rig

__all__ = [
    "flexural_rigidity", "solve", "load_matrix", "hermite_basis", "green", "rest_force",
    "LayoutError", "RigError", "Rig", "Evaluator", "FORMULATIONS", "forces",
]
