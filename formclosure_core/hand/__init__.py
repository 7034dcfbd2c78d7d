"""
Hands: a robot hand's URDF, its fingertip pads, kinematics, reach and collisions (issue 21).

This docstring is the contract between this wing and its users (the planning pipeline). The wing
sits between ``geometry`` and ``synthesis``: it may import ``geometry``, ``problem``, ``errors``,
``tolerances`` and ``limits``, never ``synthesis``, ``documents`` or ROS.

Frames and units: the object frame (mesh units, the request's frame) and the hand's base frame
(the URDF's root link; URDF lengths times ``scale`` = mesh units). ``base_pose`` (4, 4) maps
base-frame points into the object frame. Joint values: radians (prismatic: mesh units) in
arrays (``q``, ``q_full``); by name (``full_posture``, ``joint_state``), the URDF's units.

- ``FingerSpec(name, tip_link, tip_offset (3,) in the tip link's frame, tip_radius)``: the pad
  sphere; offset and radius in the URDF's units (scaled with the hand).
- ``HandModel.from_urdf(urdf_text, fingers: Mapping[str, FingerSpec], base_dir=None, scale=1.0,
  opener=None)``: ``urdf_text`` is the URDF's text, never a path (changed: a text that is not
  XML is a HandError, so a document's string cannot name a file); ``HandModel.from_urdf_file(path,
  fingers, base_dir=None, scale=1.0, opener=None)`` (added, the Python API) reads a file, through
  ``opener`` too. ``opener`` (added: ``path -> binary file``, e.g. the node's ``ConfinedOpener``)
  reads the collision meshes, its errors (``PathNotAllowed``, ``MeshNotFound``, ...) passing
  through. ``HandError`` (``errors``, code ``hand_error``) for python-fcl missing, a text that is
  not XML, a malformed URDF, an unknown tip link, a finger without joints, two fingers
  sharing a joint, a mimic joint, a movable joint without limits. Attributes: ``joint_names``
  (every movable joint, URDF order), ``lower``, ``upper`` (n,), ``fingers`` (name -> ``Finger``
  with ``.spec``, ``.joint_names``, ``.joint_indices`` into ``joint_names``, ``.length`` (mesh
  units: the joint offsets after its first joint plus the pad offset), ``.tip_offset``,
  ``.tip_radius`` (scaled)), ``base_link``.
- ``pose_matrix(position, orientation_xyzw)`` -> (4, 4): geometry_msgs/Pose convention.
- ``HandModel.full_posture(joint_positions)`` -> (n,): missing or unknown joints raise HandError
  naming them (the caller fills in defaults); values in URDF units (a prismatic joint's times
  ``scale`` into mesh units, ``joint_units``).
- ``HandModel.pad_centres(finger, base_pose, q (N, j) or (j,))`` -> (N, 3) or (3,), object frame.
- ``HandModel.solve_ik(finger, base_pose, q_full, target (3,), mesh=None, touching=())`` ->
  ``IKSolution(q (j,), residual, reached, distance, penetration)``: damped least squares within
  the limits from 8 starts; ``reached`` when residual <= 1e-4 * finger.length (``ik.REACHED``);
  ``distance`` = the residual when not reached, else 0. With ``mesh`` (the object, object frame):
  of the reached solutions, the first whose links (``only`` this finger; its pad and those of
  ``touching`` may touch) miss the mesh, else the shallowest; ``penetration`` its depth (None
  without a mesh). Added beyond the first contract: ``mesh``, ``touching``, ``penetration``.
- ``HandModel.reachable_polygon(finger, base_pose, q_full, face, radius=None, mesh=None,
  touching=(), fast=True, stop=None)`` -> ``Reach
  (polygon_lam (q, 2) counter-clockwise or (0, 2), fraction)``: convex, inside the face's convex
  hull (and every checked point inside the face itself), every vertex and 3 points per edge
  reached by IK; interior points are not all checked (see ``reach``). ``radius`` defaults to the
  finger's ``tip_radius`` (scaled). With ``mesh``, the checked points must also be reached with
  the finger's links out of the object (``solve_ik``'s mesh test, batched: ``penetrations``).
  ``fast`` (added): the workspace kept per finger, the nearest workspace sample as one more IK
  start, stalled starts stopped; ``fast=False`` is the reference path (the same polygon within
  1 % of the face in ``test_hand_reach``). Cold, one finger on one face: 1-135 ms without a mesh,
  0.4-0.7 s with one (the Allegro middle finger on the cube fixture's face;
  ``benchmarks/hand_bench.py --baseline``). ``stop`` (added): ``stop() -> bool`` asked before
  each refinement round; True ends the work and the answer is None (a caller's deadline).
- ``HandModel.penetration(base_pose, q_full, mesh, touching=(), only=None)`` -> float >= 0: the
  largest penetration depth (mesh units) of the URDF's collision shapes and the pad spheres into
  a closed mesh; the pads of ``touching`` fingers (and collision spheres inside them) are left out.
  ``only`` (finger names): just the shapes those fingers' joints move. Sound: a shape python-fcl
  finds meeting the object has a depth at least its true one (a box or cylinder: its sampled
  depth plus its sample spacing, ``collision.hit_depths``), so 0 means no link meets it (the
  allowed pads aside) and a depth within a tolerance is one.
  ``placed_shapes`` lists what is checked. ``penetrations(base_pose, q_fulls (P, n), mesh, touching, only)`` -> (P,)
  (added): the same for many postures at once, equal to the per-posture calls.
- ``HandModel.joint_state(q_full)`` -> ``{'name': [...], 'position': [...]}``, URDF units (as a
  ROS JointState: prismatic values divided by ``scale``).
- ``HandModel.link_frames(base_pose, q_full)`` -> {link: (4, 4)} (object frame).

Kinematics library: own vectorized forward kinematics over yourdfpy's parsed joints (tested
against yourdfpy's to 1e-9) and own damped least squares; Pinocchio (``pin`` 4.1) was measured
(``benchmarks/hand_kinematics_bench.py``, Allegro index finger; the README's figures, one run):
FK of 10,000 postures 16.7 ms here against 21.8 ms for Pinocchio's per-posture calls (it has no
batched call), one IK solve 0.90 against 0.69 ms, loading the hand 6.6 against 0.72 ms, installed
size 17 MB (yourdfpy and its requirements) against 352 MB (pin and its); not chosen. Collisions:
python-fcl (the ``hand`` extra) for the boolean test, sampled signed distances for the depth
(``collision``); without python-fcl, building a ``HandModel`` raises HandError naming the extra.
"""

from formclosure_core.hand.fingers import Finger, FingerSpec
from formclosure_core.hand.model import HandModel, IKSolution
from formclosure_core.hand.poses import pose_matrix
from formclosure_core.hand.reach import Reach

__all__ = ['Finger', 'FingerSpec', 'HandModel', 'IKSolution', 'Reach', 'pose_matrix']
