"""A bound skin's frames: its evaluator (cached per bind and resolution), the evaluation for the
armature's evaluated pose, and the one position write."""
from __future__ import annotations

import gc
import time
from typing import NamedTuple

import numpy as np

from . import adapter, display, registry
from .core import Evaluator, Rig, flexural_rigidity, grid
from .errors import InputError
from .predict import Predictor

BAKE_PREFIX = "odeskin "  # shape keys made by Bake

# skin name -> _Live; rebuilt from the stored arrays when the bind or resolution changed
_evaluators: dict = {}


class Timing(NamedTuple):
    """Where a skin's last evaluation went, ms: all of it, reading the bones, the force model
    and solve (odeskin.core), and the mesh write (with its checks)."""
    total: float
    read: float
    solve: float
    write: float


# skin name -> Timing of its last evaluation
timings: dict = {}


def clear() -> None:
    _evaluators.clear()
    timings.clear()
    display.clear()


def forget(skin_name: str) -> None:
    _evaluators.pop(skin_name, None)
    timings.pop(skin_name, None)
    display.clear(skin_name)


def stiffness(settings) -> float:
    """Flexural rigidity D from a skin's (or the template's) settings."""
    if settings.stiffness_mode == "DIRECT":
        if not settings.rigidity > 0:
            raise InputError("rigidity D must be positive")
        return float(settings.rigidity)
    try:
        return flexural_rigidity(settings.youngs_modulus, settings.thickness, settings.poisson_ratio)
    except ValueError as e:
        raise InputError(str(e)) from None


class _Live:
    """What a skin's frames need that only changes with a bind or a resolution change, and
    the pose it was written for ahead of the frame's evaluation (frame, subframe, pose)."""
    __slots__ = ("key", "ev", "chain", "predictor", "pending", "recheck", "mismatch", "tolerance")

    def __init__(self, key, ev, chain):
        self.key, self.ev, self.chain = key, ev, chain
        self.tolerance = POSE_TOLERANCE * max(ev.rig.size, 1e-9)  # a prediction's allowed error
        self.predictor = None  # (armature name, Predictor), made on first use
        self.pending = None
        self.recheck = True
        self.mismatch = ""


def _live(skin) -> _Live:
    s = skin.odeskin
    key = (s.bind_id, s.subdivisions)
    hit = _evaluators.get(skin.name)
    if hit is not None and hit.key == key:
        if hit.ev.crease_room != s.crease_room:
            hit.ev.crease_room = s.crease_room
        if hit.ev.thinning != s.thinning:
            hit.ev.thinning = s.thinning
        return hit
    arrays = adapter.load(skin)
    if arrays is None:
        raise InputError("the skin has lost its rig data: bind again")
    try:
        ev = Evaluator(Rig.from_arrays(arrays), s.subdivisions, dtype=np.float32)
    except (KeyError, ValueError) as e:
        raise InputError(f"the stored rig data is unreadable ({e}): bind again") from None
    chain = adapter.bound_chain(s)
    if len(chain) != len(ev.rig.rest_pose):
        raise InputError("the stored bone chain does not match the rig data: bind again")
    ev.crease_room = s.crease_room
    ev.thinning = s.thinning
    live = _evaluators[skin.name] = _Live(key, ev, chain)
    return live


def evaluator(skin) -> Evaluator:
    """The skin's evaluator (odeskin.core.Evaluator, float32) at its current resolution."""
    return _live(skin).ev


def _topology(settings, ev) -> str:
    """What the skin mesh's topology is built for."""
    return f"{settings.subdivisions}:{int(settings.use_caps)}:{ev.n_rows}x{ev.M}"


def _checked(skin):
    """The skin's armature and mesh when it can be rebuilt now (None for the mesh in Edit Mode)."""
    s = skin.odeskin
    mesh = skin.data
    if mesh is None or registry.linked_library(skin) is not None:
        raise InputError(f"'{skin.name}' or its mesh is linked from a library and read-only: "
                         "make it local (or bake the skin in its own file)")
    if mesh.is_editmode:
        return None, None  # the user is editing the skin mesh: leave it alone until Edit Mode ends
    arm = s.armature
    if arm is None:
        raise InputError("the armature was deleted: set it again and bind")
    return arm, mesh


def _space(skin, mw):
    """The skin is world-locked to the skeleton: evaluating for the bones as seen from the skin
    object gives its local coordinates directly (the evaluation commutes with affine maps)."""
    if not abs(mw.determinant()) > 1e-18:
        raise InputError(f"'{skin.name}' is scaled to zero: give the skin object a scale")
    return mw.inverted()


def evaluate(skin, depsgraph, rebuild_topology: bool = False, compiled_too: bool = False) -> None:
    """Solve the skin for the armature's evaluated pose and write the mesh positions.  A skin
    whose Playback is Compiled is left alone (its mesh holds the rest skin under its compiled
    shape keys), unless `compiled_too` (Compile sampling the live solve)."""
    if not compiled_too and skin.odeskin.playback == "COMPILED":
        return
    t0 = time.perf_counter()
    arm, mesh = _checked(skin)
    if mesh is None:
        return
    live = _live(skin)
    live.pending = None
    space = _space(skin, skin.evaluated_get(depsgraph).matrix_world)
    t_read = time.perf_counter()
    arm_eval = arm.evaluated_get(depsgraph)
    if registry.armature_left_the_scene(skin):
        raise InputError(f"the armature '{arm.name}' is not in the scene (deleted?): link it back "
                         "into the scene, or set another armature and Rebuild")
    pose = adapter.pose_matrices(arm_eval, live.chain, space)
    _write(skin, mesh, live, pose, t0, t_read, rebuild_topology)


def _write(skin, mesh, live, pose, t0, t_read, rebuild_topology=False):
    s = skin.odeskin
    ev = live.ev
    t_solve = time.perf_counter()
    collect = gc.isenabled()
    gc.disable()  # a collection of Blender's many Python objects costs more than the solve
    try:
        pts = ev.evaluate(pose, stiffness(s))
    finally:
        if collect:
            gc.enable()
    t_write = time.perf_counter()
    topology = _topology(s, ev)
    if rebuild_topology or s.topology != topology:
        adapter.remove_shape_keys(skin, BAKE_PREFIX)  # shape keys cannot follow a new topology
        adapter.remove_live_block(skin)
        flip = grid.outward_flip(ev.rig.rest_rings)
        loops, starts, _ = grid.topology(ev.n_rows, ev.M, s.use_caps, flip)
        uvs = grid.uvs(ev.sampling.row_s, ev.M, s.use_caps, flip)
        adapter.build_topology(mesh, ev.n_rows, ev.M, loops, starts, uvs)
        adapter.write_mesh_positions(mesh, pts)
        s.topology = topology
    elif len(mesh.vertices) != ev.n_rows * ev.M:
        raise InputError("the skin mesh's topology was edited: press Rebuild to restore it")
    adapter.write_positions(skin, pts)
    if s.show_forces:
        display.show(skin, ev, pose, pts)
    t1 = time.perf_counter()
    timings[skin.name] = Timing((t1 - t0) * 1000, (t_solve - t_read) * 1000,
                                (t_write - t_solve) * 1000, (t1 - t_write) * 1000)


# ------------------------------------------------- one evaluation per frame
POSE_TOLERANCE = 1e-7  # share of the rig's size a predicted bone matrix may be off by (it is Blender's to the bit on 4.5 and 5.3)
# Writing ahead costs a prediction and a check (about 0.05 ms a rig and 0.04 ms a bone above
# it) and saves Blender's second pass over what the skin touches (about 1.5 us an object in
# the file): in smaller files than this the second pass is the cheaper (bench_speed, 100 objects).
SINGLE_PASS_MIN_OBJECTS = 300


def _predictor(live, arm, scene, skin):
    """The rig's pose predictor, made again after any edit (bones renamed, reparented...)."""
    if live.recheck or live.predictor is None or live.predictor[0] != arm.name:
        live.recheck = False
        try:
            pred = Predictor(arm, live.chain)
            pred.check(scene, arm, skin)
        except KeyError as e:
            live.predictor = None
            return f"bone {e} is missing"
        live.predictor = (arm.name, pred)
    return live.predictor[1].reason


def recheck_all() -> None:
    """After an edit (a constraint, a driver, a parent...): check every rig's pose again."""
    for live in _evaluators.values():
        live.recheck = True
        live.mismatch = ""


def single_pass_reason(skin, scene) -> str:
    """Why the skin cannot be written before the frame's evaluation ("" if it can)."""
    s = skin.odeskin
    if not s.single_pass:
        return "One Evaluation per Frame is off"
    n = registry.object_count()
    if n < SINGLE_PASS_MIN_OBJECTS:
        return f"the file has {n} objects; writing ahead pays from {SINGLE_PASS_MIN_OBJECTS}"
    arm, mesh = _checked(skin)
    if mesh is None:
        return "the skin is in Edit Mode"
    live = _live(skin)
    if live.mismatch:
        return live.mismatch
    return _predictor(live, arm, scene, skin)


def write_ahead(skin, scene) -> bool:
    """Before the frame's evaluation: write the skin for the pose the armature's action gives
    at this frame, where that pose can be predicted. The frame's one evaluation then carries
    the new mesh; confirm() checks the prediction afterwards."""
    t0 = time.perf_counter()
    live = _live(skin)
    live.pending = None
    if single_pass_reason(skin, scene):
        return False
    s = skin.odeskin
    if s.topology != _topology(s, live.ev):
        return False  # a new topology is built after the evaluation
    arm, mesh = s.armature, skin.data
    mw = skin.matrix_world.copy()
    t_read = time.perf_counter()
    pose = live.predictor[1].pose(scene, arm, _space(skin, mw))
    _write(skin, mesh, live, pose, t0, t_read)
    live.pending = (scene.frame_current, scene.frame_subframe, pose)
    if s.status.startswith("Error"):
        s.status = "Bound"
    return True


def confirm(skin, scene, depsgraph) -> bool:
    """After the frame's evaluation: True if the skin was written ahead for exactly the pose
    Blender evaluated (nothing more to do); otherwise the caller evaluates it as usual, and a
    prediction that missed turns the rig's one-evaluation path off."""
    live = _evaluators.get(skin.name)
    if live is None or live.pending is None:
        return False
    frame, subframe, predicted = live.pending
    live.pending = None
    if (frame, subframe) != (scene.frame_current, scene.frame_subframe):
        return False
    arm = skin.odeskin.armature
    space = _space(skin, skin.evaluated_get(depsgraph).matrix_world)
    actual = adapter.pose_matrices(arm.evaluated_get(depsgraph), live.chain, space)
    off = np.abs(actual - predicted).max(axis=(1, 2))
    if off.max() <= live.tolerance:
        return True
    bone = live.chain[int(np.argmax(off))]
    live.mismatch = (f"the action's pose of bone '{bone}' differed from Blender's evaluation "
                     f"by {off.max():.2g}")
    return False


def evaluate_safely(skin, depsgraph, rebuild_topology: bool = False) -> bool:
    """evaluate(), with any error shown in the skin's status instead of raised."""
    try:
        evaluate(skin, depsgraph, rebuild_topology)
    except Exception as e:  # a handler must never raise
        msg = f"Error: {e}"
        try:
            if skin.odeskin.status != msg:
                skin.odeskin.status = msg
        except Exception:
            pass
        return False
    else:
        s = skin.odeskin
        if s.status.startswith("Error"):
            s.status = "Bound"
        return True
