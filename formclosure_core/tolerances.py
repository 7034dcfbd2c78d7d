"""
Every numerical tolerance of formclosure, in one documented dataclass.

Geometric tolerances are relative: they are multiplied by the object's characteristic length L
(mesh units) before use, so that a verdict does not change when a mesh is given in millimetres instead
of metres. Wrench-space tolerances apply to wrenches whose torque part is divided by L, so they are
dimensionless. Pass a ``Tolerances`` explicitly; ``DEFAULT_TOLERANCES`` is what the documents use.
"""

from dataclasses import dataclass
import math


@dataclass(frozen=True)
class Tolerances:
    """
    Tolerances used by the whole core.

    Attributes
    ----------
    zero : float
        Absolute threshold for "zero" of dimensionless quantities (unit vectors, wrench
        coordinates with torque divided by L).
    rank_relative : float
        A singular value of the wrench matrix W counts towards rank(W) when it exceeds
        ``rank_relative`` times the largest one.
    closure_margin : float
        A grasp is form-closure when the reference LP margin t* (see ``closure_lp``) exceeds this.
        Strictly positive, so that grasps exactly on the boundary of closure (origin on a facet of
        the hull of the primitive wrenches) are not called form-closure.
    agreement_band : float
        The closure tests (LP reference, the paper's reduction, the batched test) must agree on
        every grasp whose LP margin satisfies ``abs(t*) > agreement_band``. Inside the band the
        answer depends on rounding; each test is conservative there.
    coplanar_angle : float
        Radians. Two triangles may join one planar face only when their normals differ by less.
    coplanar_distance : float
        Fraction of L. Every vertex of a planar face lies within this distance of the face's plane.
    on_surface_distance : float
        Fraction of L. A contact position farther than this from the mesh surface is an error.
    merge_distance : float
        Fraction of the mesh's bounding-box diagonal. Vertices closer than this are merged on
        loading (texture coordinates and vertex normals play no part).
    unit_normal : float
        A given normal must have a norm within this of 1 (it is then normalized).
    face_selector_angle : float
        Radians. A free face chosen by ``{"normal", "point"}`` matches faces whose outward normal is
        within this angle of the given one.
    """

    zero: float = 1e-12
    rank_relative: float = 1e-9
    closure_margin: float = 1e-7
    agreement_band: float = 1e-5
    coplanar_angle: float = math.radians(0.5)
    coplanar_distance: float = 1e-5
    on_surface_distance: float = 1e-3
    merge_distance: float = 1e-9
    unit_normal: float = 1e-3
    face_selector_angle: float = math.radians(5.0)


DEFAULT_TOLERANCES = Tolerances()
