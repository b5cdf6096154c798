"""The elbow formulation: a joint that bends like a limb round its bones.

The layout puts key rings 1.25 local radii (patches.JOINT_REACH) either side of each joint
(patches.plan with keys="JOINT"), so the skin beyond them rides rigidly on its bone (but for the contact below,
on the inside of a strong bend): every patch inside a bone is the rest patch moved by that
bone (its key rings, tangents and force all move with it, and the ODE is covariant).  The
patch across a joint is solved in world space like the paper's plain formulation (rigid key rings and tangents, forces transformed by
eq. 1) with three additions, each a force or a boundary condition of the same ODE:

* Key tangents lengthened round the bend.  A Hermite curve whose end tangents keep their
  rest length cuts the corner of a bent joint and loses volume; the skin of a bent limb
  wraps round the corner.  Both end tangents of a joint's patch are scaled by
  1 / cos(beta / 2), beta the bend (the angle the child bone's direction turns through
  relative to its parent; twist does not count), which is the ratio of the distance from the
  joint to the corner of the bent limb's outline to the limb radius.  At most 2.25, its value
  at 127 degrees: a joint closing further closes about its crease like a hinge.
* Pressure.  A force p w along each curve vertex's outward normal (the rest ring's radial
  direction, transformed like every other force): the ODE's answer to it is the beam's
  u^2 (1 - u)^2 / 24 bump, and p is chosen per joint each frame so that the closed volume
  between the patch's key rings stays at its rest value (two secant steps, with the joint's
  plane step below applied in each, on at most SECANT_ROWS rows and SECANT_COLUMNS lines of
  the patch; where the target lies between the volumes the two steps are taken at, p is the
  root of the chord between their pressures; where the contact bends the volume's response
  so far that this leaves the joint more than 3 % short or over, up to three steps of false
  position bring it to within that band).  The weight w = 1 + k (2 cos^2 a - 1), a the angle of the normal
  from the direction across the bend (in the bend plane, normal to the bisecting plane),
  k = PRESSURE_ACROSS: a bent limb's flesh is squeezed on the inside of the bend and stretched
  round its outside, and the physical reference's joint widens far less on its sides than a
  uniform pressure makes it (the horse rear leg's hock at 90 degrees: 16 % wider than at rest,
  where a uniform pressure made it 54 % and this weight makes it 33 %).
* Contact.  Near a joint (within 5 joint radii, or, for skin that stands further from its
  bone, within 5 times its own distance from the bone's line: the skin that meets the other
  side of a joint bent up to 157 degrees), skin of the parent side may not cross the plane
  that bisects the bent joint, nor skin of the child side (the crease on the inside of a
  bend), and no skin comes nearer a bone of the joint than half that bone's
  rest clearance.  The plane is a soft wall, half a row spacing wide (or the crease room, the
  edge length of a coarser mesh the skin drives, where that is wider): along its normal, each
  side is mapped by a strictly increasing
  function that is the identity up to a width short of the wall and approaches the wall past
  it, so a side that did not pass through itself still does not, the two sides keep a small
  gap, and skin nearer the plane at rest than the width keeps that room.  It acts on rigid
  rows too: from about 113 degrees the rigid inner sides of the two bones would meet.  The
  wall gives, as flesh does: each ring that it flattens gets the area it lost back, as an
  offset (the lost area over the ring's perimeter) outward from the ring's centre at its
  points 1.5 to 3 wall widths and more clear of the wall (rings the wall moves by less than a
  tenth of its width keep what they lose), so the flesh a crease squeezes bulges beside it
  rather than piling up in the joint (on the bench limb at 120 degrees the cross-section at
  the joint goes from 124 % of rest without it to 104 %, the physical reference's 77 %; the
  narrowest beside it from 83 % to 90 %; the rigid rows the crease reaches, past the key
  rings, bulge by up to 6 mm, 4 % of the radius, where the physical reference moves by up to
  36 mm).  The pressure is found with this give.  The bones' keep-out follows the plane
  step, once the pressure is known: the least push that clears both bones of the joint to
  first order (radially off the one bone the skin is too near, out between them where it is
  too near both), again on the skin it moved, while any moves (at most KEEP_OUT_PASSES times).
  A push that carries skin past its side's wall (near the joint, where the bones meet on the
  plane) is undone along the plane's normal, down to the wall, so from about 115 degrees the
  crease may come nearer the bones than the keep-out; once every joint has pushed, each
  side is held to its own wall again (a row in two joints' contact, as beside a twist joint
  inside a thigh, is pushed by both).  Last, along every line of the skin,
  each side's rows are put in order along the plane's normal (a row nearer the joint no
  further from the plane than the rows beyond it, the rows at the joint between the two
  sides), and the skin at the wall in order along the plane too (nearer the joint across the
  bend as it comes nearer the joint along the limb): the inner side squeezed against the wall
  otherwise folds over itself in the crease.  Then the pressed skin slides on the wall as a
  membrane in tension would (membrane.py): a few damped steps of its in-plane relaxation
  towards the mean of its neighbours, a map that does not fold, held off the bones by their
  keep-out until the bones close past 115 degrees, so the crease neither folds at a bend axis
  slant to the rings nor snaps past 130 degrees; the volume the slide draws in bulges back
  where the skin is clear of the wall.

A twisted joint (twist.py): the patch is solved with the child's swing alone, and each row is
turned in its own plane through its share of the twist, before the contact.  Straight, the
shares follow the patch's blend; bent, the rows pressed on each other in the crease take little
of the twist and the free skin near the key rows takes it up.  The twisted rows' sheet is
relaxed on the wall with more steps, while the key rows stay on their bones.

With a model that has a pose shape, the tangent lengthening, the pressure and the contact fade
out as the joint's ratio goes from 0 to 1, so the rest, final and adjacent shapes come back exactly.

The steps, each in its own module with its physical reason and its constants: tangents.py,
twist.py, pressure.py, wall.py (the contact plane and its give), keepout.py, order.py,
membrane.py; solve.py puts them together.
"""
from __future__ import annotations

from .common import _cm, _run, _segment_distance, _unit, _volume
from .keepout import BONE_CLEARANCE, KEEP_OUT_PASSES, RELEASE_FROM, RELEASE_TO
from .membrane import MEMBRANE_RATE, MEMBRANE_STEPS
from .order import LAYER_REACH, LAYER_STEP, ORDER_STEP
from .pressure import ACROSS_ONSET, FOLD_HALVINGS, PRESSURE_ACROSS, SECANT_COLUMNS, SECANT_ROWS, SLOPE_RANGE
from .solve import Elbow
from .tangents import MAX_TANGENT_SCALE
from .twist import TWIST_ONSET
from .wall import CONTACT_REACH, CREASE_GAP, FREE_REACH, GIVE_ONSET, RESTORE_CLEAR, WALL_WIDTH, _Side

__all__ = ["Elbow", "ACROSS_ONSET", "BONE_CLEARANCE", "CONTACT_REACH", "CREASE_GAP", "FOLD_HALVINGS", "FREE_REACH", "GIVE_ONSET",
           "KEEP_OUT_PASSES", "LAYER_REACH", "LAYER_STEP", "MAX_TANGENT_SCALE", "MEMBRANE_RATE", "MEMBRANE_STEPS", "ORDER_STEP",
           "PRESSURE_ACROSS", "RELEASE_FROM", "RELEASE_TO", "RESTORE_CLEAR",
           "SECANT_COLUMNS", "SECANT_ROWS", "SLOPE_RANGE", "TWIST_ONSET", "WALL_WIDTH",
           "_Side", "_cm", "_run", "_segment_distance", "_unit", "_volume"]
