"""
A grasp request's ``hand`` block -> ``problem.HandSetup``, and the contacts that name a finger.

The block (``msg_schemas/grasp_request.schema.json``): ``urdf`` (a path, read with the mesh
loader's confinement: ``urdf_opener``), ``scale`` (URDF units to mesh units), ``base_pose``
{position, orientation [x, y, z, w]} (the hand's base link in the object frame,
geometry_msgs/Pose), ``fingers`` name -> {tip_link, tip_offset, tip_radius} (a fingertip is a
sphere about its pad centre) and ``joint_positions`` name -> value. A caller (the ROS node) may
give the URDF text (``robot_description``: text, never a path) when the block has no ``urdf``, and joint values (``joint_states``) for
the joints the block leaves out. A fixed contact ``{"finger": name}`` is that finger's pad at the
current posture, projected onto the surface (``finger_contact``); a free face names the finger
that goes there; with ``free_faces: "auto"``, ``free_fingers`` lists the fingers to place.
"""

import collections
import hashlib
import os
import threading

import numpy as np

from formclosure_core.errors import ContactOffSurface, HandError, InvalidDocument, PathNotAllowed
from formclosure_core.geometry.mesh_cache import ConfinedOpener
from formclosure_core.geometry.mesh_io import open_file
from formclosure_core.hand import FingerSpec, HandModel, pose_matrix
from formclosure_core.problem import Contact, frozen_array, HandSetup
from formclosure_core.tolerances import DEFAULT_TOLERANCES

# Hand models kept (by URDF text digest, fingers, folder, scale and the opener's confinement): a
# node serving one hand parses its URDF once.
MODEL_CACHE_ENTRIES = 16
# A quaternion's norm must be within this of 1 (it is then normalized), as a unit normal's.
QUATERNION_NORM = 1e-3


class _ModelCache:
    """A small LRU of ``HandModel`` objects, thread-safe (the node plans on a thread)."""

    def __init__(self, entries=MODEL_CACHE_ENTRIES):
        self.entries, self.models = entries, collections.OrderedDict()
        self.lock = threading.Lock()

    def get(self, text, specs, base_dir, scale, opener=open_file):
        """Return the model, read with ``opener`` (collision meshes) when not already kept.

        The key holds the opener's confinement (``allowed_dirs``, ``max_bytes``; an opener
        without them: the opener itself): a model read without limits is never handed to a
        confined caller, whose opener must see the meshes.
        """
        confinement = ((opener.allowed_dirs, getattr(opener, 'max_bytes', None))
                       if hasattr(opener, 'allowed_dirs') else opener)
        key = (hashlib.sha256(text.encode('utf-8')).hexdigest(), base_dir, float(scale),
               tuple((n, s.tip_link, tuple(s.tip_offset), float(s.tip_radius))
                     for n, s in specs.items()), confinement)
        with self.lock:
            if key in self.models:
                self.models.move_to_end(key)
                return self.models[key]
        model = HandModel.from_urdf(text, specs, base_dir=base_dir, scale=scale, opener=opener)
        with self.lock:
            self.models[key] = model
            while len(self.models) > self.entries:
                self.models.popitem(last=False)
        return model


MODELS = _ModelCache()


def urdf_opener(mesh_loader):
    """
    Return how to open a hand's URDF file and its collision meshes: confined as ``mesh_loader``
    confines its meshes.

    - None (the Python API's and the command line's default, ``mesh_cache.shared_loader``: any
      folder): any path, as for their meshes.
    - A ``MeshCache``'s bound ``load`` (the node's): a ``ConfinedOpener`` with the cache's
      allowed folders and size limit, for the URDF and every mesh it names (from a request's
      file or from ``robot_description``).
    - A loader with an ``opener`` attribute (``path -> binary file``, e.g. a ``ConfinedOpener``):
      that opener.
    - Any other loader: its confinement is unknown, so hand files are refused
      (``PathNotAllowed``): a hand ``urdf`` path, and the collision meshes a URDF names.

    The URDF's text is never taken for a path (``HandModel.from_urdf`` refuses a text that is not
    XML), so a path can reach the file system only through this opener.
    """
    if mesh_loader is None:
        return open_file
    cache = getattr(mesh_loader, '__self__', None)
    if cache is not None and hasattr(cache, 'allowed_dirs'):
        return ConfinedOpener(cache.allowed_dirs, getattr(cache, 'max_bytes', None))
    opener = getattr(mesh_loader, 'opener', None)
    if callable(opener):
        return opener
    return _refuse_hand_files


def _refuse_hand_files(path):
    """The opener for a mesh loader of unknown confinement: no hand file is read."""
    raise PathNotAllowed(f'hand file {os.fspath(path)!r}: this mesh loader says nothing of the '
                         'folders it allows (give it an opener attribute, path -> binary file, '
                         'or use a MeshCache), so no hand file is read through it')


def hand_description(block, robot_description=None, opener=open_file):
    """
    Return (URDF text, folder of its relative mesh names) of a hand block.

    Raises
    ------
    InvalidDocument
        No ``urdf`` and no ``robot_description``.
    PathNotAllowed, MeshNotFound, MeshTooLarge
        From ``opener``.
    HandError
        A file that is not UTF-8 text.

    """
    if 'urdf' in block:
        path = block['urdf']
        with opener(path) as handle:
            data = handle.read()
        try:
            text = data.decode('utf-8') if isinstance(data, bytes) else data
        except UnicodeDecodeError:
            raise HandError(f'hand urdf {path!r} is not UTF-8 text') from None
        return text, os.path.dirname(os.path.abspath(path))
    if robot_description is None:
        raise InvalidDocument('hand: no urdf, and no robot_description was given (on the node: '
                              'nothing received on the robot_description topic yet)')
    return str(robot_description), None


def finger_specs(block):
    """Return ``{name: FingerSpec}`` of a hand block's ``fingers``."""
    specs = {}
    for name, entry in block['fingers'].items():
        offset = frozen_array(entry.get('tip_offset', [0.0, 0.0, 0.0]), (3,),
                              f'hand finger {name!r} tip_offset')
        radius = float(entry['tip_radius'])
        if not np.isfinite(radius) or radius <= 0.0:
            raise HandError(f'hand finger {name!r}: tip_radius must be a positive number')
        specs[name] = FingerSpec(name, entry['tip_link'], tuple(offset.tolist()), radius)
    return specs


def base_pose(block):
    """Return the (4, 4) base pose of a hand block, the quaternion checked to be unit."""
    pose = block['base_pose']
    position = frozen_array(pose['position'], (3,), 'hand base_pose position')
    orientation = frozen_array(pose['orientation'], (4,), 'hand base_pose orientation')
    norm = float(np.linalg.norm(orientation))
    if abs(norm - 1.0) > QUATERNION_NORM:
        raise HandError(f'hand base_pose orientation must be a unit quaternion [x, y, z, w] '
                        f'(norm {norm:.6g})')
    return pose_matrix(position, orientation / norm)


def posture(model, block, joint_defaults=None):
    """
    Return the current posture (n,) in ``model.joint_names`` order.

    The block's ``joint_positions`` first, then ``joint_defaults`` (the node's latest
    ``joint_states``; joints of other robots in it are ignored). Raises ``HandError`` naming an
    unknown joint of the block, or the joints neither gives.
    """
    given = dict(block.get('joint_positions', {}))
    unknown = sorted(set(given) - set(model.joint_names))
    if unknown:
        raise HandError(f'hand joint_positions: unknown joints {unknown}; the hand has '
                        f'{list(model.joint_names)}')
    defaults = {k: float(v) for k, v in (joint_defaults or {}).items() if k in model.joint_names}
    return model.full_posture({**defaults, **given})


def free_finger_names(request, model):
    """
    Return the finger of each free finger: the free faces' ``finger`` or auto's ``free_fingers``.

    Raises
    ------
    InvalidDocument
        A free face without a finger, ``free_fingers`` a number with a hand.
    HandError
        A finger the hand block does not define.

    """
    if request['free_faces'] == 'auto':
        names = request.get('free_fingers')
        if not isinstance(names, list):
            raise InvalidDocument('with a hand and free_faces "auto", free_fingers lists the '
                                  f'fingers to place (names of hand.fingers), got {names!r}')
        return tuple(_known(model, name, f'free_fingers[{i}]') for i, name in enumerate(names))
    names = []
    for i, entry in enumerate(request['free_faces']):
        if not isinstance(entry, dict) or 'finger' not in entry:
            raise InvalidDocument(f'free_faces[{i}]: with a hand every free face names its '
                                  'finger ({"face": index, "finger": name} or {"normal", '
                                  '"point", "finger"})')
        names.append(_known(model, entry['finger'], f'free_faces[{i}]'))
    return tuple(names)


def _known(model, name, what):
    if name not in model.fingers:
        raise HandError(f'{what}: unknown finger {name!r}; the hand block defines '
                        f'{sorted(model.fingers)}')
    return name


def hand_setup(request, robot_description=None, joint_defaults=None, opener=open_file):
    """
    Return the ``HandSetup`` of a validated request with a ``hand`` block, or None without one.

    Raises
    ------
    InvalidDocument
        A contact or face naming a finger without a hand block; see ``hand_description`` and
        ``free_finger_names``.
    HandError
        A malformed URDF, an unknown tip link or finger, missing joint values, a bad pose.
    InvalidParameter
        A non-finite pose or offset.

    """
    if 'hand' not in request:
        _refuse_fingers(request)
        return None
    block = request['hand']
    text, base_dir = hand_description(block, robot_description, opener)
    model = MODELS.get(text, finger_specs(block), base_dir, float(block.get('scale', 1.0)),
                       opener)
    fixed = tuple(entry.get('finger') for entry in request.get('fixed_contacts', []))
    for i, name in enumerate(fixed):
        if name is not None:
            _known(model, name, f'fixed_contacts[{i}]')
    return HandSetup(model=model, base_pose=base_pose(block),
                     posture=posture(model, block, joint_defaults),
                     free_fingers=free_finger_names(request, model), fixed_fingers=fixed)


def hand_of_request(request, mesh_loader=None):
    """
    Return ``(HandModel, base pose (4, 4))`` of a request's hand block, for drawing the hand of
    its answer (``formclosure show``), or None: no ``hand`` block, or one without ``urdf`` (the
    node's ``robot_description``, which a file does not hold).

    Read as ``hand_setup`` reads it (the loader's confinement; the model cache). Raises as
    ``hand_description``, ``finger_specs`` and ``base_pose``.
    """
    block = request.get('hand') if isinstance(request, dict) else None
    if not isinstance(block, dict) or 'urdf' not in block:
        return None
    opener = urdf_opener(mesh_loader)
    text, base_dir = hand_description(block, None, opener)
    model = MODELS.get(text, finger_specs(block), base_dir, float(block.get('scale', 1.0)),
                       opener)
    return model, base_pose(block)


def _refuse_fingers(request):
    """Raise ``InvalidDocument`` when a request without a hand names a finger."""
    named = [f'fixed_contacts[{i}]' for i, e in enumerate(request.get('fixed_contacts', []))
             if 'finger' in e]
    faces = request['free_faces']
    if faces != 'auto':
        named += [f'free_faces[{i}]' for i, e in enumerate(faces)
                  if isinstance(e, dict) and 'finger' in e]
    elif isinstance(request.get('free_fingers'), list):
        named.append('free_fingers')
    if named:
        raise InvalidDocument(f'{", ".join(named)} name fingers, but the request has no hand '
                              'block')


def finger_contact(obj, hand, finger, i, tol=DEFAULT_TOLERANCES):
    """
    Return the ``Contact`` of fixed finger ``finger``: its pad at the posture, on the surface.

    The pad centre c (forward kinematics) is projected onto the nearest point p of the surface;
    the sphere touches when c lies on the outward side at its radius r: the gap
    ``(c - p) . n - r`` (n the face's outward normal) must be within ``tol.on_surface_distance *
    L``, else ``ContactOffSurface`` says how far (positive: short of the surface, negative: into
    the object).
    """
    model = hand.model
    centre = np.asarray(model.pad_centres(finger, hand.base_pose,
                                          hand.posture[list(model.fingers[finger].joint_indices)]),
                        dtype=float).reshape(3)
    points, _, faces = obj.closest_point(centre[None, :])
    point, face = np.asarray(points[0], dtype=float), obj.faces[int(faces[0])]
    radius = float(model.fingers[finger].tip_radius)
    gap = float((centre - point) @ face.normal) - radius
    limit = tol.on_surface_distance * float(obj.characteristic_length)
    if abs(gap) > limit:
        where = 'short of' if gap > 0.0 else 'into'
        raise ContactOffSurface(f'fixed_contacts[{i}]: finger {finger!r}\'s pad sphere (centre '
                                f'{centre.tolist()}, radius {radius:.6g}) reaches {abs(gap):.6g} '
                                f'mesh units {where} the surface at face {face.index} '
                                f'(tolerance {limit:.6g})')
    return Contact(position=point, inward_normal=face.inward_normal, face=face.index,
                   lam=face.lam(point), first_tangent=face.axes[0])
