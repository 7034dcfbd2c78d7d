"""
Certified independent contact regions (closure.regions) and the slip-tolerant answers they give.

The specification: every grasp with each contact anywhere in its own region is form-closure (by
the reference LP, sampled thousands of times on varied meshes and faces, corners included); the
facet regions contain the ball bound's disks and are much larger on the whole; the polygons lie
on their faces, non-convex ones included; the dual-hull intersection agrees with plain clipping;
the regions move with the object; slip_tolerance and the robust objective work through the
Python API.
"""

from dataclasses import replace
from pathlib import Path

from hypothesis import example, given, settings, strategies as st
import numpy as np
import pytest
from scipy.spatial import ConvexHull
from scipy.spatial.transform import Rotation

from formclosure_core import plan
from formclosure_core.documents.plan import conflicting_defaults
from formclosure_core.closure import regions
from formclosure_core.closure.contact_model import column_counts
from formclosure_core.closure.lp import reference_closure
from formclosure_core.closure.quality import epsilon_quality
from formclosure_core.closure.wrench import model_wrench_matrix, wrench_matrix
from formclosure_core.errors import InvalidDocument, InvalidParameter
from formclosure_core.geometry.object_model import load_object, object_from_mesh
from formclosure_core.problem import ContactModel, FRICTIONLESS, Status
from formclosure_core.synthesis.solve import solve
from generated_cases import MESHES, witness_problem

EXAMPLES = Path(__file__).resolve().parents[1] / 'examples'
SAMPLES_PER_ANSWER = 300


def answers(count=12, seed=5):
    """Return ok results of witness problems on every example mesh, with their problems."""
    rng = np.random.default_rng(seed)
    found = []
    for name in MESHES:
        obj = load_object(str(EXAMPLES / name))
        for k in (1, 2):
            problem, _ = witness_problem(obj, rng, k)
            result = solve(problem)
            assert result.status is Status.OK
            found.append((problem, result))
    return found[:count]


@pytest.fixture(scope='module')
def solved():
    return answers()


def wrenches(problem, positions, contacts):
    return wrench_matrix(positions, [c.inward_normal for c in contacts], problem.mu, problem.m,
                         problem.obj.center_of_mass, problem.obj.characteristic_length,
                         [c.first_tangent for c in contacts])


def sample_in_region(rng, region, contact, face):
    """A point of the region: a random convex combination of its corners, often near one."""
    corners = region.lam
    weights = rng.dirichlet(np.full(len(corners), 0.2))
    lam = weights @ corners
    return contact.position + (lam - contact.lam) @ np.asarray(face.axes)[:2]


def test_every_grasp_inside_the_regions_is_form_closure(solved):
    rng = np.random.default_rng(0)
    violations, tested = [], 0
    for problem, result in solved:
        faces = [problem.obj.faces[c.face] for c in result.contacts]
        pairs = list(zip(result.regions.contacts, result.contacts, faces))
        for s in range(SAMPLES_PER_ANSWER):
            if s < 8:  # corners: every contact at one of its region's corners
                positions = [r.points[s % len(r.points)] for r, _, _ in pairs]
            else:
                positions = [sample_in_region(rng, r, c, f) for r, c, f in pairs]
            verdict = reference_closure(wrenches(problem, positions, result.contacts))
            tested += 1
            if not verdict.form_closure:
                violations.append((problem.obj, positions, verdict.margin))
    assert tested == len(solved) * SAMPLES_PER_ANSWER >= 3000
    assert violations == []


def test_regions_certify_their_epsilon(solved):
    # the hull of the moved wrenches holds the ball of certified_epsilon: a grasp at the corners
    rng = np.random.default_rng(1)
    for problem, result in solved:
        faces = [problem.obj.faces[c.face] for c in result.contacts]
        for _ in range(20):
            positions = [sample_in_region(rng, r, c, f)
                         for r, c, f in zip(result.regions.contacts, result.contacts, faces)]
            W = wrenches(problem, positions, result.contacts)
            assert epsilon_quality(W) >= result.regions.certified_epsilon * (1 - 1e-9)


def test_regions_contain_the_contact_and_lie_on_their_faces(solved):
    for problem, result in solved:
        for region, contact in zip(result.regions.contacts, result.contacts):
            face = problem.obj.faces[contact.face]
            slack = -1e-9 * problem.obj.characteristic_length
            assert np.all(face.contains(region.lam, slack))
            inside = region.lam.mean(axis=0) * 0.5 + contact.lam * 0.5
            assert face.contains(inside, slack)
            assert regions.slip_radius(region.lam - contact.lam) == pytest.approx(
                region.slip_radius, abs=1e-12)
            assert region.slip_radius <= float(face.boundary_distance(contact.lam)) + 1e-12


def test_facet_regions_hold_the_ball_disks_and_are_larger(solved):
    ratios = []
    for problem, result in solved:
        assert result.regions.certificate == regions.FACETS
        ball = result.regions.ball_radius
        for region, contact in zip(result.regions.contacts, result.contacts):
            face = problem.obj.faces[contact.face]
            disk = min(ball, float(face.boundary_distance(contact.lam)))
            assert region.slip_radius >= disk - 1e-9 * problem.obj.characteristic_length
            if disk > 0:
                ratios.append(region.slip_radius / disk)
    # not trivially small: measured on these answers, the median facet region reaches well
    # beyond the ball bound's disk
    assert np.median(ratios) > 1.2 and max(ratios) > 3.0


def test_non_convex_face_region_stays_in_the_face():
    obj = load_object(str(EXAMPLES / 'l_block.obj'))
    face = next(f for f in obj.faces if not f.is_convex)
    rng = np.random.default_rng(3)
    hits = 0
    for _ in range(200):
        problem, _ = witness_problem(obj, rng, 1)
        if problem.free_faces[0].index != face.index:
            continue
        result = solve(problem)
        region = result.regions.contacts[-1]
        lam = rng.dirichlet(np.ones(len(region.lam)), size=400) @ region.lam
        assert np.all(face.contains(lam, -1e-9))
        hits += 1
        if hits == 3:
            break
    assert hits == 3


OUTLINE = np.array([[-1.0, -1.0], [2.0, -1.0], [2.0, 1.5], [-1.0, 1.5]])


def random_half_planes(seed, cases=40):
    """Yield (A, b): 5 to 400 random half-planes ``A x <= b`` that x = 0 satisfies (b > 0)."""
    rng = np.random.default_rng(seed)
    for _ in range(cases):
        count = int(rng.integers(5, 400))
        yield rng.normal(size=(count, 2)), rng.uniform(0.05, 2.0, size=count)


def test_dual_hull_intersection_equals_plain_clipping():
    outline = OUTLINE
    for A, b in random_half_planes(4):
        fast = regions.intersect_half_planes(A, b, outline)
        box = np.array([[-4.0, -4.0], [5.0, -4.0], [5.0, 4.0], [-4.0, 4.0]])
        plain = regions.clip_polygon(box, A, b)
        assert polygon_area(fast) == pytest.approx(polygon_area(plain), rel=1e-9)
        assert np.max(fast @ A.T - b) <= 1e-9


def random_clip_cases(rng):
    """Convex polygons of 3 to 64 corners about 0, each with 0 to 11 half-planes (some through a
    corner, some missing the polygon), as the regions' face-hull cuts give them."""
    polygons, half_planes = [], []
    for _ in range(int(rng.integers(1, 7))):
        q = int(rng.choice([3, 4, 5, 8, 16, 64]))
        angles = (np.sort(rng.uniform(0.0, 2.0 * np.pi, q)) if rng.random() < 0.5
                  else 2.0 * np.pi * np.arange(q) / q)
        polygon = (np.stack([np.cos(angles), np.sin(angles)], axis=1) * rng.uniform(0.5, 2.0)
                   + rng.normal(scale=0.05, size=2))
        r = int(rng.integers(0, 12))
        A = rng.normal(size=(r, 2))
        b = rng.uniform(-0.3, 1.5, size=r)
        if r and rng.random() < 0.3:
            b[0] = float(polygon[0] @ A[0])  # through a corner: a value of exactly 0 or nearly
        polygons.append(regions.without_straight_corners(polygon))
        half_planes.append((A, b))
    return polygons, half_planes


@settings(max_examples=300, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), slack=st.sampled_from([0.0, 1e-12, 1e-3]))
def test_batched_clip_is_clip_polygon_bit_for_bit(seed, slack):
    """clip_polygons (all contacts at once) against clip_polygon, one polygon at a time."""
    polygons, half_planes = random_clip_cases(np.random.default_rng(seed))
    batch = regions.clip_polygons(polygons, half_planes, slack)
    assert len(batch) == len(polygons)
    for polygon, (A, b), got in zip(polygons, half_planes, batch):
        want = regions.clip_polygon(polygon, A, b, slack)
        assert got.shape == want.shape
        np.testing.assert_array_equal(got, want)
    assert regions.clip_polygons([], []) == []


def test_inscribed_polygon_lies_inside_the_exact_intersection_and_nearly_fills_it():
    # the fast path (rays) against the plain one (Qhull's dual hull)
    outline = OUTLINE
    for A, b in random_half_planes(6):
        exact = regions.clip_polygon(regions.intersect_half_planes(A, b, outline),
                                     *regions.edge_half_planes(outline))
        inner = regions.clip_polygon(regions.inscribed_polygon(A, b, outline),
                                     *regions.edge_half_planes(outline))
        assert np.max(inner @ A.T - b) <= 1e-9
        # what a hand controller reads, the slip radius, is kept to cos(pi / 64); the area loses
        # most at far corners of long regions (measured on these: at least 0.96, median 0.996)
        assert regions.slip_radius(inner) >= np.cos(np.pi / 64) * regions.slip_radius(exact)
        assert 0.95 * polygon_area(exact) <= polygon_area(inner) <= polygon_area(exact) + 1e-9


def test_inscribed_polygon_dual_rays_agree_with_the_per_ray_quotients():
    # the fast path (one product of the dual points) against the plain per-ray quotients
    for A, b in random_half_planes(3):
        fast = regions.inscribed_polygon(A, b, OUTLINE)
        plain = regions.inscribed_polygon_reference(A, b, OUTLINE)
        assert fast.shape == plain.shape
        np.testing.assert_allclose(fast, plain, rtol=1e-12, atol=1e-15)
    far = np.array([[1.0, 0.0]]), np.array([1e9])  # beyond the cap: every ray stops at it
    np.testing.assert_allclose(regions.inscribed_polygon(*far, OUTLINE),
                               regions.inscribed_polygon_reference(*far, OUTLINE), rtol=1e-12)


def plain_regions(W, m, faces, lams, length):
    """The facet regions by the plain paths: per-row half-planes, per-ray quotients."""
    equations, simplices, used, shift = regions.supporting_facets(W.T)
    epsilon = float(np.min(-equations[:, -1])) - shift
    delta = max(regions.CERTIFIED_SHARE * epsilon, regions.reference_floor(W))
    rows = regions.facet_half_planes(W, used.T, m, faces, equations, simplices, length,
                                     delta + shift)
    polygons = []
    for face, lam, (A, b) in zip(faces, lams, rows):
        outer = np.asarray(face.loops_2d[0])
        outline = (outer if face.is_convex else outer[ConvexHull(outer).vertices]) - lam
        polygon = regions.clip_polygon(regions.inscribed_polygon_reference(A, b, outline),
                                       *regions.edge_half_planes(outline), 1e-12 * length)
        if not face.is_convex:
            polygon = regions._inside_face(polygon, np.asarray(face.edges_2d) - lam,
                                           1e-12 * length)
        polygons.append(polygon + lam)
    return rows, polygons


def assert_fast_path_is_the_plain_one(W, layout, faces, lams, L):
    """The fast path (dense products, the incidence of vertices and facets, the longest dual
    points first) against one row at a time and the per-ray quotients, for a layout of columns."""
    rows, plain = plain_regions(W, layout, faces, lams, L)
    equations, simplices, used, shift = regions.supporting_facets(W.T)
    floor = 0.25 * (float(np.min(-equations[:, -1])) - shift) + shift
    fast = regions.facet_dual_points(W, used.T, layout, faces, equations, simplices, L, floor)
    assert len(fast) == len(rows) == len(faces)
    # the plain rows come facet by facet (stably grouped by contact), the fast ones vertex by
    # vertex: put the plain ones in (vertex, facet) order by their integer labels
    facet = np.repeat(np.arange(len(simplices)), simplices.shape[1])
    vertex = simplices.reshape(-1)
    grouped = np.argsort(regions.column_contacts(layout, W.shape[1])[vertex], kind='stable')
    facet, vertex = facet[grouped], vertex[grouped]
    start = 0
    for dual, (A, b) in zip(fast, rows):
        labels = slice(start, start + len(b))
        start += len(b)
        expected = (A / b[:, None])[np.lexsort((facet[labels], vertex[labels]))]
        assert dual.shape == expected.shape
        if len(b):
            assert np.all(b > 0)
            np.testing.assert_allclose(dual, expected, rtol=1e-9,
                                       atol=1e-12 * np.max(np.abs(expected)))
    computed = regions.contact_regions(W, layout, faces, lams, L)
    assert computed.certificate == regions.FACETS
    for polygon, reference, lam in zip(computed.polygons, plain, lams):
        # the same convex polygon: the same support function (the rows' values carry the
        # cancellation of a_k . w_v - delta, up to 5e-13 relative on these, so a corner that is
        # straight to 1e-12 may be kept by one path and not the other)
        size = float(np.max(np.abs(reference - lam)))
        np.testing.assert_allclose(support(polygon - lam), support(reference - lam),
                                   rtol=0.0, atol=1e-9 * size)


def test_batched_dual_points_and_regions_agree_with_the_plain_paths(solved):
    for problem, result in solved:
        faces = [problem.obj.faces[c.face] for c in result.contacts]
        W = wrenches(problem, [c.position for c in result.contacts], result.contacts)
        assert_fast_path_is_the_plain_one(W, problem.m, faces,
                                          np.array([c.lam for c in result.contacts]),
                                          problem.obj.characteristic_length)


def test_batched_regions_agree_with_the_plain_paths_for_mixed_contact_models():
    # uneven columns (soft 2m, point m, frictionless 1) in random order on the cube's faces
    cube = load_object(str(EXAMPLES / 'cube.obj'))
    L = cube.characteristic_length
    choices = [ContactModel('soft', 0.1), ContactModel(FRICTIONLESS), ContactModel()]
    rng = np.random.default_rng(3)
    compared = 0
    while compared < 12:
        n = int(rng.integers(3, 6))
        models = [choices[i] for i in rng.integers(0, 3, n)]
        faces = [cube.faces[int(i)] for i in rng.integers(0, len(cube.faces), n)]
        lams = np.array([f.lam(f.centroid) + rng.uniform(-0.7, 0.7, 2) for f in faces])
        W = model_wrench_matrix([f.point(lam) for f, lam in zip(faces, lams)],
                                [f.inward_normal for f in faces], 0.6, 4, cube.center_of_mass,
                                L, models, [f.axes[0] for f in faces])
        if regions.supporting_facets(W.T) is None or not reference_closure(W).form_closure:
            continue
        assert_fast_path_is_the_plain_one(W, column_counts(models, 4), faces, lams, L)
        compared += 1


def test_a_layout_that_does_not_add_up_is_refused():
    problem, result = answers(count=1)[0]
    faces = [problem.obj.faces[c.face] for c in result.contacts]
    W = wrenches(problem, [c.position for c in result.contacts], result.contacts)
    lams = [c.lam for c in result.contacts]
    L = problem.obj.characteristic_length
    counts = [problem.m] * len(faces)
    with pytest.raises(ValueError, match='column layout'):
        regions.contact_regions(W, counts[:-1] + [problem.m - 1, 1], faces, lams, L)
    with pytest.raises(ValueError, match='column layout'):
        regions.contact_regions(W[:, :-problem.m], problem.m, faces, lams, L)
    regions.contact_regions(W, counts, faces, lams, L)  # the right one


def support(polygon, directions=360):
    """The support function of a polygon (q, 2) on evenly turning directions."""
    angles = 2.0 * np.pi * np.arange(directions) / directions
    return (polygon @ np.stack([np.cos(angles), np.sin(angles)])).max(axis=0)


def test_longest_dual_points_first_change_no_ray():
    # many dual points, a few of them long: the prefilter must give the plain maxima
    rng = np.random.default_rng(7)
    for _ in range(20):
        count = int(rng.integers(100, 3000))
        dual = rng.normal(size=(count, 2)) * rng.uniform(0.01, 1.0, size=(count, 1)) ** 3
        fast = regions.inscribed_polygon_of_dual(dual, OUTLINE)
        plain = regions.inscribed_polygon_reference(dual, np.ones(count), OUTLINE)
        assert fast.shape == plain.shape
        np.testing.assert_allclose(fast, plain, rtol=1e-12, atol=1e-15)


def test_inscribed_polygons_of_many_contacts_are_each_contacts_own():
    # stacked contacts (none, one, few and many dual points, some beyond every cap) give the
    # polygon each contact gets alone, but for the last bits of BLAS's products (its kernels
    # for one point and for a stack round differently)
    rng = np.random.default_rng(11)
    for _ in range(20):
        n = int(rng.integers(1, 7))
        duals = [rng.normal(size=(int(c), 2)) * rng.uniform(0.01, 1.0, size=(int(c), 1)) ** 3
                 for c in rng.choice([0, 1, 2, 3, 5, 90, 400, 2000], size=n)]
        outlines = [OUTLINE * rng.uniform(0.2, 3.0) for _ in range(n)]
        stacked = regions.inscribed_polygons_of_duals(duals, outlines)
        assert len(stacked) == n
        for polygon, dual, outline in zip(stacked, duals, outlines):
            alone = regions.inscribed_polygon_of_dual(dual, outline)
            assert polygon.shape == alone.shape
            np.testing.assert_allclose(polygon, alone, rtol=0.0,
                                       atol=1e-14 * float(np.abs(alone).max()))


def polygon_area(points):
    x, y = points[:, 0], points[:, 1]
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


def test_ridges_closed_sees_a_missing_facet():
    points = np.vstack([np.eye(6), -np.ones((1, 6))])
    simplices = ConvexHull(points).simplices
    assert regions.ridges_closed(simplices)
    assert not regions.ridges_closed(simplices[1:])
    assert not regions.ridges_closed(np.vstack([simplices, simplices[:1]]))  # a ridge in three
    # a facet listed three times: its ridges come four times, an even count of equal pairs
    # (the pairs check alone passes), and only the check that no pair repeats the one before it
    # sees it
    quadruple = np.vstack([simplices, simplices[:1], simplices[:1]])
    assert not regions.ridges_closed(quadruple)


@settings(max_examples=50, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(7, 16), st.integers(0, 3))
def test_ridges_closed_counts_as_numpy_unique(seed, count, dropped):
    simplices = ConvexHull(np.random.default_rng(seed).normal(size=(count, 6))).simplices
    simplices = np.vstack([simplices[dropped:], simplices[:dropped // 2]])
    base = int(simplices.max()) + 1
    ridges = np.sort(simplices, axis=1)[:, [[k for k in range(6) if k != r] for r in range(6)]]
    _, seen = np.unique(ridges @ base ** np.arange(4, -1, -1), return_counts=True)
    assert regions.ridges_closed(simplices) == bool(np.all(seen == 2))


def test_lp_ball_radius_is_a_lower_bound_of_epsilon(solved):
    for problem, result in solved:
        positions = [c.position for c in result.contacts]
        W = wrenches(problem, positions, result.contacts)
        verdict = reference_closure(W)
        bound = regions.lp_ball_radius(W, verdict.alpha)
        assert 0.0 < bound <= epsilon_quality(W)


@settings(max_examples=6, deadline=None)
@given(st.integers(0, 10_000))
@example(899)  # one of the two hulls needs the joggle
def test_regions_move_with_the_object(seed):
    rng = np.random.default_rng(seed)
    base = load_object(str(EXAMPLES / 'cube.obj'))
    problem, _ = witness_problem(base, rng, 1)
    result = solve(problem)
    rotation = Rotation.random(random_state=seed).as_matrix()
    shift = rng.normal(size=3)
    moved_mesh = base.mesh.copy()
    moved_mesh.apply_transform(np.block([[rotation, shift[:, None]], [np.zeros((1, 3)), 1.0]]))
    moved = object_from_mesh(moved_mesh)
    contacts = result.contacts
    points = np.array([rotation @ c.position + shift for c in contacts])
    faces = [moved.faces[int(i)] for i in moved.closest_point(points)[2]]  # face order may move
    W = wrench_matrix(points,
                      [rotation @ c.inward_normal for c in contacts], problem.mu, problem.m,
                      moved.center_of_mass, moved.characteristic_length,
                      [rotation @ c.first_tangent for c in contacts])
    lams = [f.lam(p) for f, p in zip(faces, points)]
    again = regions.contact_regions(W, problem.m, faces, lams, moved.characteristic_length)
    # equal up to rounding, and up to the joggle where one of the two hulls needed it: each
    # half-plane then moves by a few JOGGLE of the wrench size (seen: 2e-9 of L on a radius)
    np.testing.assert_allclose(again.slip_radii, result.regions.slip_radii(), rtol=1e-6,
                               atol=1e3 * regions.JOGGLE * moved.characteristic_length)


def request(**changes):
    document = {'request_id': 'regions', 'mesh_path': str(EXAMPLES / 'cube.obj'),
                'mesh_scale': 2.0, 'center_of_mass': [0.0, 0.0, 0.0],
                'fixed_contacts': [{'position': [2.0, 1.5, 1.5]}, {'position': [0.2, 2.0, -1.5]},
                                   {'position': [-0.5, -0.5, 2.0]}],
                'free_faces': [{'normal': [0.0, -1.0, 0.0], 'point': [0.0, -2.0, 0.0]}],
                'friction_coefficient': 0.3, 'cone_edges': 8, 'objective': 'com_projection'}
    document.update(changes)
    return document


def free_slip(answer):
    return min(c['slip_radius'] for c in answer['contacts'] if c['role'] == 'free')


def test_slip_tolerance_is_met_and_costs_u():
    plain = plan(request())
    asked = 0.1
    tolerant = plan(request(slip_tolerance=asked))
    assert plain['status'] == tolerant['status'] == 'ok'
    assert free_slip(plain) < asked <= free_slip(tolerant)
    assert tolerant['quality']['u'] >= plain['quality']['u']
    assert 'settled among' in tolerant['message']


def test_robust_objective_beats_the_paper_objectives_on_slip():
    paper = plan(request())
    robust = plan(request(objective='robust'))
    assert robust['status'] == 'ok' and robust['quality']['objective'] == 'robust'
    assert free_slip(robust) > 10 * free_slip(paper)
    assert robust['quality']['u'] == pytest.approx(robust['quality']['u_centroid'])


def test_unreachable_slip_tolerance_is_no_solution_with_the_best_radius():
    answer = plan(request(slip_tolerance=50.0))  # beyond the 4 x 4 face
    assert answer['status'] == 'no_solution' and not answer['contacts']
    assert 'slip_tolerance' in answer['message'] and 'best smallest' in answer['message']


def test_default_answers_are_unchanged_by_regions():
    # the paper's behaviour: slip_tolerance 0 keeps the method's answer itself
    answer = plan(request())
    assert 'settled among' not in answer['message']
    assert answer['region_certificate']['kind'] == regions.FACETS


def test_answers_without_regions_keep_contacts_margin_and_epsilon(solved):
    """contact_regions false: the same placement and LP margin, each region its contact."""
    for problem, result in solved:
        off = solve(replace(problem, contact_regions=False))
        assert off.status is Status.OK
        for with_regions, without in zip(result.contacts, off.contacts):
            np.testing.assert_array_equal(without.position, with_regions.position)
        assert off.quality.lp_margin == result.quality.lp_margin
        # epsilon from Qhull through epsilon_quality instead of the regions' own hull
        assert off.quality.epsilon == pytest.approx(result.quality.epsilon, rel=1e-9)
        assert off.regions.certificate == regions.NOT_COMPUTED and off.warnings == result.warnings
        assert off.regions.certified_epsilon == off.regions.ball_radius == 0.0
        for region, contact in zip(off.regions.contacts, off.contacts):
            np.testing.assert_array_equal(region.lam, contact.lam[None, :])
            np.testing.assert_allclose(region.points, contact.position[None, :], atol=1e-12)
            assert region.slip_radius == 0.0
        positions = [c.position for c in off.contacts]
        assert reference_closure(wrenches(problem, positions, off.contacts)).form_closure


def test_contact_regions_false_document_and_what_it_cannot_serve():
    on, off = plan(request()), plan(request(contact_regions=False))
    assert on['status'] == off['status'] == 'ok'
    assert off['region_certificate'] == {'kind': 'not_computed', 'certified_epsilon': 0.0,
                                         'ball_radius': 0.0}
    assert [c['position'] for c in off['contacts']] == [c['position'] for c in on['contacts']]
    assert all(c['slip_radius'] == 0.0 and c['region']['points'] == [c['position']]
               for c in off['contacts'])
    for changes, word in (({'objective': 'robust'}, 'robust'),
                          ({'slip_tolerance': 0.1}, 'slip_tolerance')):
        refused = plan(request(contact_regions=False, **changes))
        assert refused['status'] == 'error' and refused['error']['code'] == 'invalid_request'
        assert word in refused['error']['message'] and 'contact_regions' in \
            refused['error']['message']
        # the same pair as defaults (the node's parameters) is named before any request
        assert [field for field, _ in conflicting_defaults({'contact_regions': False, **changes})] \
            == ['contact_regions']


def test_contact_regions_checked_by_the_problem_itself(solved):
    problem, _ = solved[0]
    for changes, word in (({'objective': 'robust'}, 'robust'),
                          ({'slip_tolerance': 0.1}, 'slip_tolerance')):
        with pytest.raises(InvalidDocument, match=word):
            replace(problem, contact_regions=False, **changes)
    with pytest.raises(InvalidParameter, match='contact_regions must be true or false'):
        replace(problem, contact_regions='false')


def test_auto_request_without_regions_ranks_by_epsilon():
    # as many grasps as the cube has faces: every ok face is answered, with regions or without
    document = {**request(), 'free_faces': 'auto', 'free_fingers': 1, 'max_grasps': 6,
                'time_budget_s': 5.0}
    on, off = plan(document), plan({**document, 'contact_regions': False})
    assert on['status'] == off['status'] == 'ok' and len(off['grasps']) >= 2
    assert all(g['region_certificate']['kind'] == 'not_computed' and g['slip_radius'] == 0.0
               for g in off['grasps'])
    epsilons = [g['quality']['epsilon'] for g in off['grasps']]
    assert epsilons == sorted(epsilons, reverse=True)
    assert sorted(g['faces'] for g in off['grasps']) == sorted(g['faces'] for g in on['grasps'])
