"""
Every numerical tolerance of formclosure, in one documented dataclass.

Geometric tolerances are relative: they are multiplied by the object's characteristic length L
(mesh units) before use, so that a verdict does not change when a mesh is given in millimetres
instead of metres. Wrench-space tolerances apply to wrenches whose torque part is divided by L, so
they are dimensionless. Pass a ``Tolerances`` explicitly; ``DEFAULT_TOLERANCES`` is what the
documents use.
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
        A grasp is form-closure when the reference LP margin t* (see ``closure.lp``) exceeds this.
        Strictly positive, so that grasps exactly on the boundary of closure (origin on a facet of
        the hull of the primitive wrenches) are not called form-closure.
    certificate_alpha_slack : float
        Closure certificates (``lp.verify_certificate`` and its vectorized copy
        ``batched.verify_certificates`` read the same three fields, so the two checks
        cannot drift): weights alpha (dimensionless, sum 1) with W alpha = 0 back a claimed LP
        margin t when min(alpha) >= t - ``certificate_alpha_slack`` (rounding in the solver's
        alpha; absolute).
    certificate_sum : float
        Closure certificates: ``abs(sum(alpha) - 1)`` must be at most this (absolute).
    certificate_residual : float
        Closure certificates: ``max|W alpha| / max(1, max|W|)`` must be at most this times the
        claimed margin t (the residual relative to the largest wrench coordinate, and small
        against the margin it supports).
    paper_margin : float
        The paper's test (``inequality_systems.proposition3``, used by ``closure.paper``): the
        origin must lie inside conv(Q) of the reduced points with a depth of at least about this
        times the point scale max_i |q_i| (relative; every inequality is relaxed by
        ``paper_margin`` times the scale). A different quantity from ``closure_margin`` (an LP
        weight), with the same default value.
    hull_margin : float
        ``quality.hull_closure``: every facet plane of the hull of the primitive wrenches must
        lie farther than this from the origin (a distance in wrench space, dimensionless). A
        different quantity from ``closure_margin``, with the same default value.
    emptiness_certificate : float
        ``emptiness.certificate_holds``: a Theorem 2 certificate y is accepted when max|y^T A|
        (and, for a strict system, y^T b) is at most this times the size of the rows it uses,
        sum_i y_i (|a_i| + |b_i|) (relative; rounding in the certificate's construction, with
        divisions by |v . a_i| near ``zero``, can exceed ``zero`` itself).
    force_residual : float
        ``inequality_systems.lifted_systems``: a reduction belongs to the forces F of W0 only
        when every reduced point's force residual max|M F^T| is at most this (dimensionless;
        rounding is about 1e-16 per column, a larger residual means other forces).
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
        Radians. A free face chosen by ``{"normal", "point"}`` matches faces whose outward normal
        is within this angle of the given one.
    face_selector_distance : float
        Fraction of L. A face chosen by ``{"normal", "point"}`` must have its plane within this
        distance of the point (near a slit the pieces' union closed, within the slit's width:
        ``pieces.Body.slit_gap``); a face elsewhere that shares the normal is never chosen.
    ik_residual : float
        Fraction of a finger's length (``hand.Finger.length``). A free finger reaches its
        contact when inverse kinematics puts its pad sphere's centre within this of the target
        (contact + radius * outward normal). A hand link may penetrate the object by at most
        ``on_surface_distance * L`` (the contact position tolerance), and a fixed finger's pad
        sphere may miss the surface by as much.
    """

    zero: float = 1e-12
    rank_relative: float = 1e-9
    closure_margin: float = 1e-7
    certificate_alpha_slack: float = 1e-9
    certificate_sum: float = 1e-6
    certificate_residual: float = 1e-6
    paper_margin: float = 1e-7
    hull_margin: float = 1e-7
    emptiness_certificate: float = 1e-9
    force_residual: float = 1e-9
    agreement_band: float = 1e-5
    coplanar_angle: float = math.radians(0.5)
    coplanar_distance: float = 1e-5
    on_surface_distance: float = 1e-3
    merge_distance: float = 1e-9
    unit_normal: float = 1e-3
    face_selector_angle: float = math.radians(5.0)
    face_selector_distance: float = 1e-5
    ik_residual: float = 1e-4


DEFAULT_TOLERANCES = Tolerances()
