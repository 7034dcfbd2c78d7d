"""
Pure conversions from result documents to ROS messages (no node, no ``rclpy.init``).

A result document (``msg_schemas/grasp_result.schema.json``) lists contacts with ``position``
(object frame, mesh units), ``inward_normal`` (unit, pointing into the object: the direction the
fingertip pushes) and ``lambda1_axis`` (unit, in the face plane). A contact pose is the frame
whose z axis is the inward normal and whose x axis is the lambda1 axis; y = z x x. Quaternions
are ROS order ``(x, y, z, w)``. Every message of one request carries the same header. With a
hand, a result's ``hand_joint_state`` becomes a ``sensor_msgs/JointState``
(``joint_state_message``) and the fingertips' pad spheres (centre = contact + tip radius *
outward normal) are drawn in the ``finger_pads`` markers.
"""

import json
import math

from formclosure_core import DEFAULT_TOLERANCES, pyramid_edges
from formclosure_core.documents.scene import torsion_radius
from geometry_msgs.msg import Point, Pose, PoseArray, Quaternion
import numpy as np
from scipy.spatial.transform import Rotation
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool, ColorRGBA, Header, String
from visualization_msgs.msg import Marker, MarkerArray

# Visual sizes as fractions of the marker size handed in (RViz only; no effect on results).
MARKER_SIZE_FRACTION = 0.04      # contact sphere diameter / characteristic length L (the node's)
PYRAMID_LENGTH_FRACTION = 3.0   # pyramid edge length / contact sphere diameter
LINE_WIDTH_FRACTION = 0.1       # pyramid line width / contact sphere diameter
FACE_ALPHA = 0.35               # opacity of the free faces
COLORS = {'fixed': (0.2, 0.4, 1.0, 1.0), 'free': (1.0, 0.5, 0.0, 1.0),
          'pyramid': (0.1, 0.8, 0.1, 1.0), 'face': (1.0, 0.9, 0.2, FACE_ALPHA),
          'pad': (0.8, 0.8, 0.8, 0.6)}


def contact_rotations(inward_normals, lambda1_axes, tol=DEFAULT_TOLERANCES):
    """
    Return the contact frames as rotation matrices, columns (x, y, z).

    Parameters
    ----------
    inward_normals : (n, 3) float
        Unit inward normals (object frame): the frames' z axes.
    lambda1_axes : (n, 3) float
        Unit face axes, perpendicular to the normals: the frames' x axes (re-orthogonalized).
    tol : Tolerances
        ``unit_normal`` bounds both norms' distance from 1 and ``|x . z|``.

    Returns
    -------
    (n, 3, 3) float
        Right-handed orthonormal frames; column 2 is the inward normal.

    Raises
    ------
    ValueError
        When an axis is not unit or the axes are not perpendicular within ``tol.unit_normal``.

    """
    z = np.asarray(inward_normals, dtype=float).reshape(-1, 3)
    x = np.asarray(lambda1_axes, dtype=float).reshape(-1, 3)
    for name, axes in (('inward_normal', z), ('lambda1_axis', x)):
        if np.any(np.abs(np.linalg.norm(axes, axis=1) - 1.0) > tol.unit_normal):
            raise ValueError(f'{name} is not a unit vector')
    if np.any(np.abs(np.sum(x * z, axis=1)) > tol.unit_normal):
        raise ValueError('lambda1_axis is not perpendicular to inward_normal')
    z = z / np.linalg.norm(z, axis=1, keepdims=True)
    x = x - np.sum(x * z, axis=1, keepdims=True) * z
    x = x / np.linalg.norm(x, axis=1, keepdims=True)
    return np.stack([x, np.cross(z, x), z], axis=2)


def contact_quaternions(inward_normals, lambda1_axes, tol=DEFAULT_TOLERANCES):
    """
    Return the contact frames as unit quaternions ``(x, y, z, w)`` with ``w >= 0``.

    Vectorized through ``scipy.spatial.transform.Rotation``; ``contact_quaternion`` is the plain
    per-contact path the node uses for the few contacts of one result (tested to agree).

    Parameters
    ----------
    inward_normals, lambda1_axes : (n, 3) float
        See ``contact_rotations``.
    tol : Tolerances
        See ``contact_rotations``.

    Returns
    -------
    (n, 4) float

    Examples
    --------
    >>> q = contact_quaternions([[0.0, 0.0, 1.0]], [[1.0, 0.0, 0.0]])
    >>> q.round(6).tolist()
    [[0.0, 0.0, 0.0, 1.0]]

    """
    rotations = contact_rotations(inward_normals, lambda1_axes, tol)
    if rotations.shape[0] == 0:
        return np.zeros((0, 4))
    quats = Rotation.from_matrix(rotations).as_quat()  # scipy: scalar last, like ROS
    return quats * np.where(quats[:, 3:] < 0.0, -1.0, 1.0)


def _unit(v, name, tol):
    norm = math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
    if abs(norm - 1.0) > tol.unit_normal:
        raise ValueError(f'{name} is not a unit vector')
    return [v[0] / norm, v[1] / norm, v[2] / norm]


def contact_quaternion(inward_normal, lambda1_axis, tol=DEFAULT_TOLERANCES):
    """
    Return one contact frame as a unit quaternion ``(x, y, z, w)``, ``w >= 0``, in plain Python.

    Hand-written because numpy and scipy cost ~100 us per call on 3-vectors, a tenth of the
    node's whole overhead budget; ``contact_quaternions`` (scipy) is the reference. Same frame,
    checks and errors as ``contact_rotations``; the matrix -> quaternion step is Shepperd's
    method (the largest of w, x, y, z is computed first, for accuracy).

    Parameters
    ----------
    inward_normal, lambda1_axis : sequence of 3 float
        z and x axes, see ``contact_rotations``.
    tol : Tolerances

    Returns
    -------
    tuple of 4 float

    """
    z = _unit(inward_normal, 'inward_normal', tol)
    x = _unit(lambda1_axis, 'lambda1_axis', tol)
    dot = x[0] * z[0] + x[1] * z[1] + x[2] * z[2]
    if abs(dot) > tol.unit_normal:
        raise ValueError('lambda1_axis is not perpendicular to inward_normal')
    x = _unit([x[k] - dot * z[k] for k in range(3)], 'lambda1_axis', tol)
    y = [z[1] * x[2] - z[2] * x[1], z[2] * x[0] - z[0] * x[2], z[0] * x[1] - z[1] * x[0]]
    return _matrix_to_quaternion(((x[0], y[0], z[0]), (x[1], y[1], z[1]), (x[2], y[2], z[2])))


def _matrix_to_quaternion(m):
    trace = m[0][0] + m[1][1] + m[2][2]
    squares = (1.0 + trace, 1.0 + 2 * m[0][0] - trace, 1.0 + 2 * m[1][1] - trace,
               1.0 + 2 * m[2][2] - trace)  # 4 w^2, 4 x^2, 4 y^2, 4 z^2
    k = max(range(4), key=squares.__getitem__)
    r = 0.5 * math.sqrt(squares[k])  # the largest component; the others follow from it
    if k == 0:
        q = ((m[2][1] - m[1][2]) / (4 * r), (m[0][2] - m[2][0]) / (4 * r),
             (m[1][0] - m[0][1]) / (4 * r), r)
    elif k == 1:
        q = (r, (m[0][1] + m[1][0]) / (4 * r), (m[0][2] + m[2][0]) / (4 * r),
             (m[2][1] - m[1][2]) / (4 * r))
    elif k == 2:
        q = ((m[0][1] + m[1][0]) / (4 * r), r, (m[1][2] + m[2][1]) / (4 * r),
             (m[0][2] - m[2][0]) / (4 * r))
    else:
        q = ((m[0][2] + m[2][0]) / (4 * r), (m[1][2] + m[2][1]) / (4 * r), r,
             (m[1][0] - m[0][1]) / (4 * r))
    return tuple(-c for c in q) if q[3] < 0.0 else q


def make_header(stamp, frame_id):
    """Return a ``std_msgs/Header`` with the given ``builtin_interfaces/Time`` and frame."""
    return Header(stamp=stamp, frame_id=frame_id)


def contacts_to_pose_array(result, header, tol=DEFAULT_TOLERANCES):
    """
    Return the contact poses of a result document as a ``geometry_msgs/PoseArray``.

    Parameters
    ----------
    result : dict
        Result document; ``contacts`` in document order (fixed in request order, then free).
    header : std_msgs.msg.Header
        Shared header (stamp, frame).
    tol : Tolerances
        See ``contact_rotations``.

    Returns
    -------
    PoseArray
        One pose per contact (position = contact point, orientation z = inward normal,
        x = lambda1 axis); empty when the document has no contacts.

    """
    poses = []
    for contact in result.get('contacts') or []:
        q = contact_quaternion(contact['inward_normal'], contact['lambda1_axis'], tol)
        x, y, z = (float(v) for v in contact['position'])
        poses.append(Pose(position=Point(x=x, y=y, z=z),
                          orientation=Quaternion(x=q[0], y=q[1], z=q[2], w=q[3])))
    return PoseArray(header=header, poses=poses)


def closure_to_bool(result):
    """Return ``std_msgs/Bool``: true only when the document says form_closure with status ok."""
    return Bool(data=bool(result.get('form_closure')) and result.get('status') == 'ok')


def _finite(value):
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_finite(v) for v in value]
    return value


def result_to_string(result):
    """
    Return the result document as a ``std_msgs/String`` of strict JSON.

    Non-finite floats (not JSON) become ``null``; numpy scalars are converted by ``float``/``int``.
    """
    try:
        text = json.dumps(result, allow_nan=False, default=_to_builtin)
    except ValueError:
        text = json.dumps(_finite(json.loads(json.dumps(result, default=_to_builtin))),
                          allow_nan=False)
    return String(data=text)


def _to_builtin(value):
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    raise TypeError(f'{type(value).__name__} is not JSON serializable')


def _role_color(contact):
    """Return the colour of a result contact's role: free fingers one, fixed contacts another."""
    return _color('free' if contact.get('role') == 'free' else 'fixed')


def _color(name):
    r, g, b, a = COLORS[name]
    return ColorRGBA(r=r, g=g, b=b, a=a)


def _points(array):
    return [Point(x=float(p[0]), y=float(p[1]), z=float(p[2])) for p in np.reshape(array, (-1, 3))]


def _marker(header, ns, kind, size):
    marker = Marker(header=header, ns=ns, id=0, type=kind, action=Marker.ADD)
    marker.pose.orientation.w = 1.0
    marker.scale.x = marker.scale.y = marker.scale.z = float(size)
    return marker


def pyramid_segments(positions, inward_normals, lambda1_axes, mu, m, length):
    """
    Return line segments drawing each contact's friction pyramid outside the object.

    The pyramid's apex is the contact point; its m edges (``friction.pyramid_edges``, first edge
    along the lambda1 axis) point along the pushing force, so they are drawn from
    ``p - length * e`` to ``p``, plus the rim joining consecutive edge ends.

    Parameters
    ----------
    positions, inward_normals, lambda1_axes : (n, 3) float
        Object frame; mesh units, unit vectors.
    mu : float
        Friction coefficient (>= 0).
    m : int
        Pyramid edges (>= 3).
    length : float
        Drawn edge length, mesh units.

    Returns
    -------
    (n * 2 * m, 2, 3) float
        Segment end points.

    """
    p = np.asarray(positions, dtype=float).reshape(-1, 1, 3)
    edges = pyramid_edges(np.reshape(inward_normals, (-1, 3)), mu, m,
                          np.reshape(lambda1_axes, (-1, 3)))
    ends = p - length * edges  # (n, m, 3)
    spokes = np.stack([ends, np.broadcast_to(p, ends.shape)], axis=2)
    rim = np.stack([ends, np.roll(ends, -1, axis=1)], axis=2)
    return np.concatenate([spokes, rim], axis=1).reshape(-1, 2, 3)


def region_strips(header, contacts, width):
    """
    Return a closed LINE_STRIP marker per contact region (ns ``contact_regions``, id = index).

    Corners from ``region.points`` (object frame), moved ``width`` along the contact's outward
    normal; regions of fewer than three corners (the contact alone) are not drawn.
    """
    strips = []
    for index, contact in enumerate(contacts):
        corners = np.asarray((contact.get('region') or {}).get('points', []), dtype=float)
        if len(corners) < 3:
            continue
        lifted = corners + width * np.asarray(contact['normal'], dtype=float)
        strip = _marker(header, 'contact_regions', Marker.LINE_STRIP, width)
        strip.id = index
        strip.color = _role_color(contact)
        strip.points = _points(np.vstack([lifted, lifted[:1]]))
        strips.append(strip)
    return strips


def torsion_strips(header, contacts, length, width, sections=32):
    """
    Return a closed LINE_STRIP circle per soft contact: its torsion ring (ns ``torsion_rings``).

    The circle lies about the contact's normal, in the face plane lifted ``width`` along the
    outward normal, of radius ``scene.torsion_radius(torsional_friction, length)`` (gamma, mesh
    units, kept between ``scene.TORSION_RADII`` times L so that it shows); id = the contact's
    index, coloured by role. Contacts of other models are not drawn.
    """
    strips = []
    for index, contact in enumerate(contacts):
        if contact.get('contact_model') != 'soft':
            continue
        inward = np.asarray(contact['inward_normal'], dtype=float)
        first = np.asarray(contact['lambda1_axis'], dtype=float)
        second = np.cross(inward, first)
        radius = torsion_radius(float(contact.get('torsional_friction', 0.0)), length)
        angles = np.linspace(0.0, 2.0 * np.pi, sections + 1)  # the last closes the circle
        centre = np.asarray(contact['position'], dtype=float) - width * inward
        circle = centre + radius * (np.cos(angles)[:, None] * first
                                    + np.sin(angles)[:, None] * second)
        strip = _marker(header, 'torsion_rings', Marker.LINE_STRIP, width)
        strip.id = index
        strip.color = _role_color(contact)
        strip.points = _points(circle)
        strips.append(strip)
    return strips


def normal_arrows(header, contacts, length, width):
    """
    Return an ARROW per frictionless contact: its one wrench's force (ns ``contact_normals``).

    From ``position - length * inward_normal`` (outside the object) to the contact, pointing the
    way the fingertip pushes; shaft diameter ``width``; id = the contact's index.
    """
    arrows = []
    for index, contact in enumerate(contacts):
        if contact.get('contact_model') != 'frictionless':
            continue
        tip = np.asarray(contact['position'], dtype=float)
        tail = tip - length * np.asarray(contact['inward_normal'], dtype=float)
        arrow = _marker(header, 'contact_normals', Marker.ARROW, width)
        arrow.id = index
        arrow.scale.y, arrow.scale.z = 3.0 * width, 0.25 * length  # head diameter and length
        arrow.color = _color('pyramid')
        arrow.points = _points([tail, tip])
        arrows.append(arrow)
    return arrows


def joint_state_message(result, header):
    """
    Return the result's ``hand_joint_state`` as a ``sensor_msgs/JointState``, or None.

    ``name`` and ``position`` (radians; prismatic: mesh units) for the whole hand, velocity and
    effort empty; None when the result has no joint state (no hand, or not ``ok``).
    """
    state = result.get('hand_joint_state')
    if not state:
        return None
    return JointState(header=header, name=[str(n) for n in state['name']],
                      position=[float(v) for v in state['position']])


def pad_markers(header, contacts, pad_radii):
    """
    Return one SPHERE marker per contact held by a finger of ``pad_radii``: its pad sphere.

    Parameters
    ----------
    contacts : list of dict
        Result contacts; those with a ``finger_name`` in ``pad_radii`` are drawn.
    pad_radii : Mapping[str, float]
        Pad sphere radius of each finger, mesh units.

    Returns
    -------
    list of Marker
        Namespace ``finger_pads``, id = the contact's index, centre = position + radius *
        outward normal, diameter 2 * radius.

    """
    markers = []
    for i, contact in enumerate(contacts):
        radius = pad_radii.get(contact.get('finger_name'))
        if radius is None:
            continue
        sphere = _marker(header, 'finger_pads', Marker.SPHERE, 2.0 * float(radius))
        sphere.id = i
        centre = np.asarray(contact['position'], float) + float(radius) * np.asarray(
            contact['normal'], float)
        sphere.pose.position = _points(centre)[0]
        sphere.color = _color('pad')
        markers.append(sphere)
    return markers


def result_to_markers(result, header, *, mu, cone_edges, size, face_triangles=None,
                      pad_radii=None):
    """
    Return RViz markers for a result: contacts drawn by contact model, regions, free faces.

    By each contact's ``contact_model`` (default ``point``), as ``documents.scene`` draws
    pictures: a point contact has its friction pyramid, a soft one its pyramid and a torsion
    ring (``torsion_strips``), a frictionless one only its normal arrow (``normal_arrows``).

    Parameters
    ----------
    result : dict
        Result document.
    header : std_msgs.msg.Header
        Shared header.
    mu : float
        Friction coefficient used by the request (for the pyramids of point and soft contacts).
    cone_edges : int
        Pyramid edges used by the request.
    size : float
        Contact sphere diameter, mesh units (pyramids and arrows are
        ``PYRAMID_LENGTH_FRACTION`` longer); the object's L is the result's
        ``characteristic_length``, else ``size / MARKER_SIZE_FRACTION`` (the node's sizing).
    face_triangles : Mapping[int, (k, 3, 3) float], optional
        Triangles of each free face (object frame), drawn when the face holds a free contact.
    pad_radii : Mapping[str, float], optional
        With a hand: each finger's pad sphere radius (mesh units), drawn by ``pad_markers``.

    Returns
    -------
    MarkerArray
        First a DELETEALL marker (clears the previous request's markers), then namespaces
        ``contacts`` (SPHERE_LIST, coloured by role), ``friction_pyramids`` (LINE_LIST, the
        point and soft contacts'), ``torsion_rings`` (a closed LINE_STRIP per soft contact, id =
        its index), ``contact_normals`` (an ARROW per frictionless contact, id = its index),
        ``contact_regions`` (one closed LINE_STRIP per contact with a region of several corners,
        id = the contact's index, coloured by role, lifted by one line width along the outward
        normal so that it shows above the face), ``free_faces`` (TRIANGLE_LIST) and
        ``finger_pads`` (``pad_markers``), each present only when there is something to draw.

    """
    markers = [Marker(header=header, action=Marker.DELETEALL)]
    contacts = result.get('contacts') or []
    object_length = result.get('characteristic_length') or size / MARKER_SIZE_FRACTION
    if contacts:
        spheres = _marker(header, 'contacts', Marker.SPHERE_LIST, size)
        spheres.points = _points([c['position'] for c in contacts])
        spheres.colors = [_role_color(c)
                          for c in contacts]
        markers.append(spheres)
        width, length = LINE_WIDTH_FRACTION * size, PYRAMID_LENGTH_FRACTION * size
        rubbing = [c for c in contacts if c.get('contact_model', 'point') != 'frictionless']
        if rubbing:  # point and soft contacts: their friction pyramids
            lines = _marker(header, 'friction_pyramids', Marker.LINE_LIST, width)
            lines.color = _color('pyramid')
            lines.points = _points(pyramid_segments(
                [c['position'] for c in rubbing], [c['inward_normal'] for c in rubbing],
                [c['lambda1_axis'] for c in rubbing], mu, cone_edges, length))
            markers.append(lines)
        markers += torsion_strips(header, contacts, object_length, width)
        markers += normal_arrows(header, contacts, length, width)
        markers += region_strips(header, contacts, width)
        markers += pad_markers(header, contacts, pad_radii or {})
    faces = sorted({c['face'] for c in contacts if c.get('role') == 'free' and 'face' in c})
    if face_triangles and faces:
        tris = [np.asarray(face_triangles[f]) for f in faces if f in face_triangles]
        if tris:
            patch = _marker(header, 'free_faces', Marker.TRIANGLE_LIST, 1.0)
            patch.color = _color('face')
            patch.points = _points(np.concatenate(tris))
            markers.append(patch)
    return MarkerArray(markers=markers)
