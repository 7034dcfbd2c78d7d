"""
The numeric ranges of the request fields: one table for the schemas, the planner and the node.

``FIELD_RANGES`` is read by ``problem.Problem`` and ``documents.plan`` (requests, answered with
``invalid_parameter``), by ``documents.schemas`` (every ``minimum``/``maximum`` keyword of a field
named here in ``msg_schemas/`` must state this range, checked when a schema is loaded) and by
``formclosure_ros.parameters`` (the node's parameters of the same names and their descriptors).
Units: ``friction_coefficient`` is Coulomb's mu (dimensionless), ``cone_edges`` counts pyramid
edges, ``time_budget_s`` is in seconds, ``work_budget`` in units of deterministic search work
(``budget``: about one LP each), ``free_fingers`` counts the free fingers (the entries of
``free_faces``, or the request's ``free_fingers`` with ``free_faces: "auto"``), ``max_grasps``
counts the answers an ``auto`` request asks for, ``approach_cone`` is an angle in radians,
``piece_gap`` is a fraction of the object's bounding-box diagonal (``geometry.pieces``),
``slip_tolerance`` is in mesh units (its bound only keeps it finite), ``torsional_friction``
(a soft contact's torsion coefficient) in mesh units too, ``mesh_scale`` is the
factor from file units to mesh units, ``coordinate`` bounds every entry of a request's 3-vectors
(positions, normals, centres of mass; the schemas' ``vector3``).
"""

from dataclasses import dataclass
import math
import numbers
from typing import Optional

from formclosure_core.errors import InvalidParameter


@dataclass(frozen=True)
class Range:
    """
    A numeric range ``low <= x <= high`` (``low < x`` when ``low_open``).

    Attributes
    ----------
    low, high : float or int
        The bounds, finite.
    low_open : bool
        The low bound itself is outside (``time_budget_s > 0``).
    integer : bool
        Only integers are in the range.

    Examples
    --------
    >>> Range(0.0, 600.0, low_open=True).reason(0.0)
    'must be > 0.0 (got 0.0)'
    >>> Range(3, 64, integer=True).reason(65)
    'must be <= 64 (got 65)'
    >>> Range(3, 64, integer=True).text('cone_edges')
    '3 <= cone_edges <= 64'

    """

    low: float
    high: float
    low_open: bool = False
    integer: bool = False

    def reason(self, value) -> Optional[str]:
        """Return why ``value`` is outside the range (or not a finite number), else None."""
        if isinstance(value, bool) or not isinstance(value, numbers.Real):
            return f'must be a number (got {value!r})'
        if not math.isfinite(value):
            return f'must be finite (got {value})'
        if self.integer and int(value) != value:
            return f'must be an integer (got {value})'
        if self.low_open and not value > self.low:
            return f'must be > {self.low} (got {value})'
        if not self.low_open and value < self.low:
            return f'must be >= {self.low} (got {value})'
        if value > self.high:
            return f'must be <= {self.high} (got {value})'
        return None

    def check(self, name, value):
        """
        Return ``value`` when it is in the range.

        Raises
        ------
        InvalidParameter
            ``'<name> <reason>'`` otherwise.

        """
        reason = self.reason(value)
        if reason is not None:
            raise InvalidParameter(f'{name} {reason}')
        return value

    def text(self, name):
        """Return the range as a formula in ``name``, e.g. ``'0 < time_budget_s <= 600'``."""
        return f"{self.low:g} {'<' if self.low_open else '<='} {name} <= {self.high:g}"

    def schema_keywords(self):
        """Return the JSON Schema keywords that state this range (as ``msg_schemas/`` has them)."""
        low = 'exclusiveMinimum' if self.low_open else 'minimum'
        return {low: self.low, 'maximum': self.high}


FIELD_RANGES = {
    'friction_coefficient': Range(0.0, 10.0),
    'cone_edges': Range(3, 64, integer=True),
    'time_budget_s': Range(0.0, 600.0, low_open=True),
    'work_budget': Range(1, 1_000_000_000, integer=True),
    'free_fingers': Range(1, 4, integer=True),
    # frictionless free fingers (form-closure needs 7 frictionless contacts): 7 free fingers of
    # free_faces "auto" on the bundled examples plan in 0.3-0.4 s, or use the whole budget
    'free_fingers_frictionless': Range(1, 7, integer=True),
    'max_grasps': Range(1, 64, integer=True),
    'approach_cone': Range(0.0, math.pi),
    'piece_gap': Range(0.0, 0.1),
    'slip_tolerance': Range(0.0, 1e9),
    # a soft contact's torque about its normal per unit normal force (mesh units); bounded to
    # stay finite, like slip_tolerance
    'torsional_friction': Range(0.0, 1e9),
    # the radius of a soft contact's circular patch (mesh units), for its torsional friction
    'patch_radius': Range(0.0, 1e9),
    'mesh_scale': Range(0.0, 1e6, low_open=True),
    # every coordinate of a request's points and vectors (mesh units): far beyond any object,
    # and small enough that squared distances and torques stay finite
    'coordinate': Range(-1e9, 1e9),
}


def check_field(name, value):
    """Return ``value`` when it lies in ``FIELD_RANGES[name]``, else raise ``InvalidParameter``."""
    return FIELD_RANGES[name].check(name, value)


def free_finger_range(frictionless=False):
    """Return the range of the number of free fingers (wider for frictionless fingers)."""
    return FIELD_RANGES['free_fingers_frictionless' if frictionless else 'free_fingers']


def check_free_fingers(count, frictionless=False):
    """Return ``count`` (entries of ``free_faces``) when in range; raise ``InvalidParameter``."""
    return free_finger_range(frictionless).check(
        'the number of free fingers (free_faces entries)', count)
