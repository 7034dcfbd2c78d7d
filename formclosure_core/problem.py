"""
The typed grasp-synthesis problem and its result.

Data forms: every vector is a read-only ``(3,)`` float array in the object frame, mesh units
(after ``mesh_scale``); a contact's ``lam`` is a read-only ``(2,)`` float array, the position in
its face's frame (origin at a face vertex, axes ``face.axes[0]`` and ``face.axes[1]``, mesh
units). Contacts
carry the INWARD normal (the direction the fingertip pushes, the friction cone's axis); documents
carry the outward one. Arrays are converted, checked (shape, finite, unit) and frozen once, at
construction: a ``Problem`` or ``Result`` that exists is well formed.
"""

from dataclasses import dataclass, field
import enum
import math
import types
from typing import Any, Mapping, Optional, Tuple

import numpy as np

from formclosure_core.errors import InvalidDocument, InvalidParameter
from formclosure_core.limits import check_field, check_free_fingers, FIELD_RANGES
from formclosure_core.tolerances import DEFAULT_TOLERANCES

METHODS = ('default', 'search', 'potential')
# Contact models (``ContactModel``): what wrenches a fingertip can apply (``closure.contact_model``
# builds their linearized wrench sets).
POINT, SOFT, FRICTIONLESS = 'point', 'soft', 'frictionless'
CONTACT_MODELS = (POINT, SOFT, FRICTIONLESS)
# The paper's methods (its reduction) are defined for point contacts with friction only.
POINT_ONLY_METHODS = ('search', 'potential')
OBJECTIVES = ('centroid', 'com_projection', 'robust')
MAX_FREE_FINGERS = FIELD_RANGES['free_fingers'].high
MAX_CONE_EDGES = FIELD_RANGES['cone_edges'].high
# ``all_finite`` checks arrays of at most this many entries in Python floats (performance knob)
SMALL_ARRAY = 32


class Status(enum.Enum):
    """Outcome of a synthesis; the values are the documents' words."""

    OK = 'ok'
    NO_SOLUTION = 'no_solution'
    INFEASIBLE = 'infeasible'
    ERROR = 'error'


def frozen_array(values, shape, what):
    """
    Return ``values`` as a read-only float array of ``shape``; raise if it has another or NaN.

    Raises
    ------
    InvalidParameter
        When the shape differs or an entry is not finite.

    Examples
    --------
    >>> a = frozen_array([1, 2, 3], (3,), 'x')
    >>> a.tolist(), a.flags.writeable
    ([1.0, 2.0, 3.0], False)

    """
    array = np.array(values, dtype=float)
    if array.shape != tuple(shape) or not all_finite(array):
        raise InvalidParameter(f'{what} must be finite with shape {tuple(shape)}, got {values!r}')
    array.setflags(write=False)
    return array


def all_finite(array):
    """
    Return whether every entry of a float array is finite.

    ``math.isfinite`` on the entries of a small array (a contact's 3-vectors: 0.5 us against
    4.8 us for ``np.all(np.isfinite(a))``, whose dispatch dominates at this size), numpy's
    for larger ones; the same answer either way.
    """
    if array.size <= SMALL_ARRAY:
        return all(map(math.isfinite, array.reshape(-1).tolist()))
    return bool(np.isfinite(array).all())


def unit_vector(values, what, tol=DEFAULT_TOLERANCES):
    """
    Return ``values`` normalized, read-only, after checking that its norm is 1 within tolerance.

    Raises
    ------
    InvalidParameter
        When not a finite 3-vector or when ``abs(norm - 1) > tol.unit_normal``.

    """
    array = frozen_array(values, (3,), what)
    norm = float(np.linalg.norm(array))
    if abs(norm - 1.0) > tol.unit_normal:
        raise InvalidParameter(f'{what} must be a unit vector (norm {norm:.6g})')
    return frozen_array(array / norm, (3,), what)


def _finite_number(value, what):
    number = float(value)
    if not math.isfinite(number):
        raise InvalidParameter(f'{what} must be a finite number, got {value!r}')
    return number


@dataclass(frozen=True)
class ContactModel:
    """
    What wrenches one contact can apply (its linearized set: ``closure.contact_model``).

    Attributes
    ----------
    name : str
        ``point`` (Coulomb friction, the paper's model), ``soft`` (soft finger: friction plus a
        torque about the normal of at most ``torsional_friction`` times the normal force) or
        ``frictionless`` (the normal force only, whatever mu says).
    torsional_friction : float
        Mesh units, >= 0 (``limits.FIELD_RANGES``): the torsion coefficient gamma of a soft
        contact, ``|tau_n| <= gamma f_n``; ignored (kept 0) by the other models.

    Raises
    ------
    InvalidParameter
        An unknown name, or a torsional friction outside its range.

    Examples
    --------
    >>> [ContactModel(name, 0.01).torsional_friction for name in ('soft', 'point')]
    [0.01, 0.0]

    """

    name: str = POINT
    torsional_friction: float = 0.0

    def __post_init__(self):
        """Check the name and the coefficient."""
        if self.name not in CONTACT_MODELS:
            raise InvalidParameter(f'contact_model must be one of {CONTACT_MODELS}, '
                                   f'got {self.name!r}')
        gamma = _finite_number(self.torsional_friction, 'torsional_friction')
        check_field('torsional_friction', gamma)
        object.__setattr__(self, 'torsional_friction', gamma if self.name == SOFT else 0.0)

    @property
    def idle_torsion(self):
        """Return whether this is a soft contact without torsion (it applies a point's wrenches)."""
        return self.name == SOFT and self.torsional_friction == 0.0


POINT_CONTACT = ContactModel()


@dataclass(frozen=True)
class Contact:
    """
    One fingertip contact.

    Attributes
    ----------
    position : (3,) float
        Contact point, object frame, mesh units.
    inward_normal : (3,) float
        Unit, pointing into the object: the direction the fingertip pushes.
    face : int or None
        Planar face index of the object (None for a contact given without a mesh face).
    lam : (2,) float or None
        Position in the face's frame, mesh units.
    first_tangent : (3,) float
        Unit, perpendicular to ``inward_normal``: the friction pyramid's first edge direction (the
        face's lambda1 axis, so the answer is invariant under rigid motions) and the contact
        pose's x axis. Re-orthogonalized against the normal at construction.
    model : ContactModel
        The contact model (default: the point contact with friction).

    Raises
    ------
    InvalidParameter
        When an array is malformed, the normal is not unit (``DEFAULT_TOLERANCES.unit_normal``) or
        the tangent is parallel to the normal.

    """

    position: np.ndarray
    inward_normal: np.ndarray
    face: Optional[int]
    lam: Optional[np.ndarray]
    first_tangent: np.ndarray
    model: ContactModel = POINT_CONTACT

    def __post_init__(self):
        """Convert, check and freeze the arrays."""
        set_ = object.__setattr__
        set_(self, 'position', frozen_array(self.position, (3,), 'contact position'))
        normal = unit_vector(self.inward_normal, 'contact inward_normal')
        set_(self, 'inward_normal', normal)
        if self.face is not None:
            set_(self, 'face', int(self.face))
        if self.lam is not None:
            set_(self, 'lam', frozen_array(self.lam, (2,), 'contact lambda'))
        tangent = frozen_array(self.first_tangent, (3,), 'contact first_tangent')
        tangent = tangent - float(tangent @ normal) * normal
        norm = float(np.linalg.norm(tangent))
        if norm <= DEFAULT_TOLERANCES.unit_normal:
            raise InvalidParameter('contact first_tangent is parallel to its normal')
        set_(self, 'first_tangent', frozen_array(tangent / norm, (3,), 'contact first_tangent'))

    @property
    def normal(self):
        """Return the outward unit normal ``-inward_normal``, (3,) float."""
        return -self.inward_normal


def check_method_models(method, models):
    """
    Raise unless ``method`` is defined for every contact model in ``models``.

    Raises
    ------
    InvalidDocument
        A method of ``POINT_ONLY_METHODS`` (the paper's reduction and its two methods are defined
        for point contacts with friction) with a soft or frictionless contact.

    """
    others = sorted({model.name for model in models} - {POINT})
    if method in POINT_ONLY_METHODS and others:
        raise InvalidDocument(f"method {method!r} (the paper's reduction) is defined for point "
                              f"contacts with friction only, not {' or '.join(others)} "
                              "contacts; use method 'default'")


def check_regions_use(contact_regions, objective, slip_tolerance):
    """
    Raise unless the request's use of contact regions holds together.

    Raises
    ------
    InvalidDocument
        ``contact_regions`` False with the ``robust`` objective (it maximizes the regions' slip
        radius) or a ``slip_tolerance`` above 0 (it bounds that radius from below).

    """
    if contact_regions:
        return
    if objective == 'robust':
        raise InvalidDocument("objective 'robust' maximizes the contact regions' slip radius: "
                              'it needs contact_regions true')
    if slip_tolerance > 0.0:
        raise InvalidDocument(f'slip_tolerance {slip_tolerance:g} bounds the contact regions\' '
                              'slip radius: it needs contact_regions true')


@dataclass(frozen=True)
class HandSetup:
    """
    The hand of a request: its model, where its base is, its posture and which finger is where.

    Attributes
    ----------
    model : HandModel
        ``formclosure_core.hand.HandModel`` (kinematics, reach, penetration; this module
        imports no wing, so it is typed ``Any``).
    base_pose : (4, 4) float
        Maps points of the hand's base frame into the object frame (mesh units), read-only.
    posture : (n,) float
        Current joint values in ``model.joint_names`` order (rad or mesh units), read-only.
    free_fingers : tuple of str
        The finger of each free face, in ``Problem.free_faces`` order (distinct).
    fixed_fingers : tuple of (str or None)
        The finger of each fixed contact (None: a contact of no finger of this hand).

    Raises
    ------
    InvalidParameter
        A non-finite or malformed pose or posture, a finger named twice.

    """

    model: Any
    base_pose: np.ndarray
    posture: np.ndarray
    free_fingers: Tuple[str, ...]
    fixed_fingers: Tuple[Optional[str], ...] = ()

    def __post_init__(self):
        """Convert, check and freeze the arrays."""
        set_ = object.__setattr__
        set_(self, 'base_pose', frozen_array(self.base_pose, (4, 4), 'hand base_pose'))
        posture = np.array(self.posture, dtype=float).reshape(-1)
        set_(self, 'posture', frozen_array(posture, posture.shape, 'hand joint positions'))
        set_(self, 'free_fingers', tuple(str(f) for f in self.free_fingers))
        set_(self, 'fixed_fingers', tuple(None if f is None else str(f)
                                          for f in self.fixed_fingers))
        named = list(self.free_fingers) + [f for f in self.fixed_fingers if f is not None]
        twice = sorted({f for f in named if named.count(f) > 1})
        if twice:
            raise InvalidParameter(f'hand fingers named for more than one contact: {twice}')

    @property
    def touching(self):
        """Return the fingers whose pad touches the object (fixed and free), a tuple of str."""
        return tuple(f for f in self.fixed_fingers if f is not None) + self.free_fingers


@dataclass(frozen=True)
class Problem:
    """
    A grasp-synthesis problem: place one finger on each free face so that the grasp is closure.

    Attributes
    ----------
    obj : ObjectModel
        The object (mesh, planar faces, centre of mass, characteristic length L).
    fixed_contacts : tuple of Contact
        Fingertips already placed, in request order.
    free_faces : tuple of PlanarFace
        One face per free finger (1 to ``MAX_FREE_FINGERS``; 1 to 7 when every free finger is
        frictionless, ``limits.free_finger_range``), in request order; may repeat.
    mu : float
        Coulomb friction coefficient (``limits.FIELD_RANGES``: 0 <= mu <= 10).
    m : int
        Pyramid edges per contact, 3 <= m <= ``MAX_CONE_EDGES``.
    method : str
        One of ``METHODS``.
    objective : str
        One of ``OBJECTIVES``. ``robust``: the largest smallest free-finger slip radius
        (``Regions``), ties broken by the ``centroid`` index.
    time_budget_s : float
        Seconds of search (``limits.FIELD_RANGES``: 0 < t <= 600); with ``work_budget``, the
        safety net that ends a runaway search.
    options : Mapping
        Method parameters (read-only), see ``msg_schemas/grasp_request.schema.json``.
    request_id : str
    frame_id : str or None
    slip_tolerance : float
        Mesh units, >= 0: every free finger's slip radius must be at least this.
    work_budget : int or None
        Units of deterministic search work (``budget``: about one LP each; ``limits``:
        1 <= w <= 1e9) that bound the search, with ``time_budget_s`` as the safety net; None:
        the time budget alone.
    contact_model : ContactModel
        The request's default contact model: every free finger's, unless ``free_models`` gives
        its own (fixed contacts carry their own, ``Contact.model``).
    hand : HandSetup or None
        The hand whose fingers hold the grasp: each free face's finger must reach its contact
        (``synthesis.reach``). None: fingertips anywhere on the faces (no kinematics).
    free_models : tuple of ContactModel
        Each free finger's own model, in ``free_faces`` order; empty: every free finger has
        ``contact_model``. ``finger_models`` gives them either way, ``models`` every contact's.
    contact_regions : bool
        Certify each contact's region (``closure.regions``); False: the regions are the contacts
        themselves (``regions.point_regions``), which the ``robust`` objective and a
        ``slip_tolerance`` above 0 cannot work with.

    Raises
    ------
    InvalidParameter
        mu, m, the number of free fingers or the time budget outside ``limits.FIELD_RANGES``
        or not finite, an unknown method or objective; ``free_models`` neither empty nor one
        per free face; a hand whose free fingers are not one per free face; a
        ``contact_regions`` that is not a bool.
    InvalidDocument
        A method of ``POINT_ONLY_METHODS`` with a contact that is not a point contact; regions
        turned off with the ``robust`` objective or a ``slip_tolerance`` (``check_regions_use``).

    """

    obj: Any
    fixed_contacts: Tuple[Contact, ...]
    free_faces: Tuple[Any, ...]
    mu: float
    m: int
    method: str = 'default'
    objective: str = 'centroid'
    time_budget_s: float = 1.0
    options: Mapping[str, Any] = field(default_factory=dict)
    request_id: str = ''
    frame_id: Optional[str] = None
    slip_tolerance: float = 0.0
    work_budget: Optional[int] = None
    contact_model: ContactModel = POINT_CONTACT
    hand: Optional['HandSetup'] = None
    free_models: Tuple[ContactModel, ...] = ()
    contact_regions: bool = True

    def __post_init__(self):
        """Check the parameters and freeze the containers."""
        set_ = object.__setattr__
        set_(self, 'fixed_contacts', tuple(self.fixed_contacts))
        set_(self, 'free_faces', tuple(self.free_faces))
        set_(self, 'free_models', tuple(self.free_models))
        if self.free_models and len(self.free_models) != len(self.free_faces):
            raise InvalidParameter(f'{len(self.free_models)} free-finger contact models for '
                                   f'{len(self.free_faces)} free faces')
        if self.hand is not None and len(self.hand.free_fingers) != len(self.free_faces):
            raise InvalidParameter(f'{len(self.free_faces)} free faces but '
                                   f'{len(self.hand.free_fingers)} free fingers of the hand')
        set_(self, 'options', types.MappingProxyType(dict(self.options)))
        set_(self, 'mu', _finite_number(self.mu, 'friction_coefficient'))
        set_(self, 'time_budget_s', _finite_number(self.time_budget_s, 'time_budget_s'))
        check_field('friction_coefficient', self.mu)
        set_(self, 'm', int(check_field('cone_edges', self.m)))
        check_free_fingers(len(self.free_faces),
                           all(model.name == FRICTIONLESS for model in self.finger_models))
        if self.method not in METHODS:
            raise InvalidParameter(f'method must be one of {METHODS}, got {self.method!r}')
        if self.objective not in OBJECTIVES:
            raise InvalidParameter(f'objective must be one of {OBJECTIVES}, '
                                   f'got {self.objective!r}')
        check_field('time_budget_s', self.time_budget_s)
        set_(self, 'slip_tolerance', _finite_number(self.slip_tolerance, 'slip_tolerance'))
        check_field('slip_tolerance', self.slip_tolerance)
        if self.work_budget is not None:
            set_(self, 'work_budget', int(check_field('work_budget', self.work_budget)))
        check_method_models(self.method, self.models)
        if not isinstance(self.contact_regions, (bool, np.bool_)):
            raise InvalidParameter(f'contact_regions must be true or false, got '
                                   f'{self.contact_regions!r}')
        set_(self, 'contact_regions', bool(self.contact_regions))
        check_regions_use(self.contact_regions, self.objective, self.slip_tolerance)

    @property
    def finger_models(self):
        """Return each free finger's ``ContactModel``, in ``free_faces`` order."""
        return self.free_models or (self.contact_model,) * self.n_free

    @property
    def models(self):
        """Return every contact's ``ContactModel``: the fixed contacts', then the free fingers'."""
        return tuple(c.model for c in self.fixed_contacts) + self.finger_models

    @property
    def n_free(self):
        """Return the number of free fingers k."""
        return len(self.free_faces)

    @property
    def n_contacts(self):
        """Return the number of contacts, fixed and free."""
        return len(self.fixed_contacts) + len(self.free_faces)


@dataclass(frozen=True)
class Quality:
    """
    Quality of a form-closure answer.

    Attributes
    ----------
    lp_margin : float
        Reference LP margin t* (dimensionless, > ``tol.closure_margin``).
    epsilon : float
        Ferrari-Canny epsilon of the primitive wrenches (torque divided by L).
    u : float
        The minimized index (``objective``; the ``centroid`` one for ``robust``), mesh units
        squared.
    objective : str
        One of ``OBJECTIVES``.
    u_centroid : float
        The centroid index of the answer (equal to ``u`` when the objective is ``centroid``).

    """

    lp_margin: float
    epsilon: float
    u: float
    objective: str
    u_centroid: float


@dataclass(frozen=True)
class ContactRegion:
    """
    A contact's certified region: a convex polygon on its face (see ``Regions``).

    Attributes
    ----------
    lam : (q, 2) float
        Corners in the face's (lambda1, lambda2) frame, counter-clockwise seen from outside,
        mesh units (one corner, the contact, when the certificate gives no room).
    points : (q, 3) float
        The same corners in the object frame, in the plane through the contact parallel to the
        face.
    slip_radius : float
        Mesh units: the largest disk about the contact inside the polygon (and the face).

    """

    lam: np.ndarray
    points: np.ndarray
    slip_radius: float

    def __post_init__(self):
        """Freeze the arrays."""
        lam = np.array(self.lam, dtype=float).reshape(-1, 2)
        points = np.array(self.points, dtype=float).reshape(-1, 3)
        for array in (lam, points):
            array.setflags(write=False)
        object.__setattr__(self, 'lam', lam)
        object.__setattr__(self, 'points', points)
        object.__setattr__(self, 'slip_radius', float(self.slip_radius))


@dataclass(frozen=True)
class Regions:
    """
    Independent contact regions of an answer: every grasp with each contact anywhere in its own
    region is form-closure, with epsilon at least ``certified_epsilon``.

    Attributes
    ----------
    certificate : str
        The proof that gave them: ``wrench_hull_facets``, ``wrench_ball`` or ``contact_points``
        (``closure.regions``).
    certified_epsilon : float
        Dimensionless (torque divided by L).
    ball_radius : float
        Mesh units: the slip radius the wrench-space ball bound alone gives every contact (before
        clipping to the faces), for comparison.
    contacts : tuple of ContactRegion
        In the order of ``Result.contacts``.

    """

    certificate: str
    certified_epsilon: float
    ball_radius: float
    contacts: Tuple[ContactRegion, ...]

    def slip_radii(self, start=0):
        """Return the slip radii of the contacts from ``start`` on, (n - start,) float."""
        return np.array([c.slip_radius for c in self.contacts[start:]], dtype=float)


@dataclass(frozen=True)
class SearchStats:
    """
    What a method did.

    Attributes
    ----------
    method : str
        One of ``METHODS``.
    iterations : int
        Layers (search), gradient steps (potential) or rounds (default).
    closure_evaluations : int
        Candidate placements tested for form-closure (any test).
    searched : str
        Human-readable account of what was searched.
    work_units : int
        Units of search work spent (``budget``: about one LP each; they depend only on the
        problem).

    """

    method: str
    iterations: int = 0
    closure_evaluations: int = 0
    searched: str = ''
    work_units: int = 0


@dataclass(frozen=True)
class Result:
    """
    Outcome of a synthesis.

    Attributes
    ----------
    status : Status
    contacts : tuple of Contact
        Fixed contacts in request order, then the free fingers in ``free_faces`` order; empty
        unless ``status`` is ``Status.OK``.
    quality : Quality or None
        Present exactly when ``status`` is ``Status.OK``.
    search : SearchStats
    message : str
        Human-readable summary (what was searched, why infeasible, ...).
    timings : Mapping of str to float
        Seconds (``time.perf_counter``): at least ``total_s``.
    warnings : tuple of str
    fixed_count : int
        How many of ``contacts`` are fixed (the first ones).
    regions : Regions or None
        Present exactly when ``status`` is ``Status.OK``.
    hand : HandAnswer or None
        With a hand (``Problem.hand``): the fingers' reach of their faces, and with ``ok`` the
        joint targets (``synthesis.reach.HandAnswer``).

    Raises
    ------
    ValueError
        When status, contacts and quality disagree (e.g. ``ok`` without quality).

    """

    status: Status
    contacts: Tuple[Contact, ...]
    quality: Optional[Quality]
    search: SearchStats
    message: str
    timings: Mapping[str, float]
    warnings: Tuple[str, ...] = ()
    fixed_count: int = 0
    regions: Optional[Regions] = None
    hand: Any = None

    def __post_init__(self):
        """Check consistency and freeze the containers."""
        set_ = object.__setattr__
        set_(self, 'status', Status(self.status))
        set_(self, 'contacts', tuple(self.contacts))
        set_(self, 'warnings', tuple(str(w) for w in self.warnings))
        set_(self, 'timings', types.MappingProxyType({k: float(v)
                                                     for k, v in self.timings.items()}))
        ok = self.status is Status.OK
        if ok != (self.quality is not None) or ok != bool(self.contacts) or \
                ok != (self.regions is not None):
            raise ValueError(f'a {self.status.value} result must have contacts, quality and '
                             'regions exactly when ok')
        if 'total_s' not in self.timings:
            raise ValueError('timings must include total_s')

    @property
    def form_closure(self):
        """Return True exactly for ``Status.OK`` (confirmed by the reference LP test)."""
        return self.status is Status.OK
