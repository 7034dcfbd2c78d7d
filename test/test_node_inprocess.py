"""
In-process tests of the grasp planner node (launch-free rclpy).

The node and a probe node run on one SingleThreadedExecutor in a background thread, each test in
its own Context and namespace (conftest: per-run ROS_DOMAIN_ID, localhost-only discovery). The
probe publishes requests and waits for outputs by ``request_id``, with timeouts, never sleeps.
Shutdown order: executor.shutdown, thread.join, destroy nodes, context.try_shutdown.
"""

import json
import os
from pathlib import Path
import signal
import threading
import time
import uuid

from formclosure_core.documents.plan import plan
from formclosure_core.documents.schemas import validate
from formclosure_core.geometry.mesh_cache import MeshCache
from formclosure_ros.node import GraspPlannerNode
from formclosure_ros.solver_process import SolverProcess, SolverProcessDied
from formclosure_ros.worker import RequestWorker
from geometry_msgs.msg import PoseArray
import numpy as np
import pytest
import rclpy
from rclpy.exceptions import ParameterException
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from reference_check import reference_verdict
from std_msgs.msg import Bool, String
from visualization_msgs.msg import Marker, MarkerArray

EXAMPLES = Path(__file__).resolve().parents[1] / 'examples'
CUBE = EXAMPLES / 'cube.obj'
TIMEOUT_S = 20.0
BURST = 200
SEND_QOS = QoSProfile(reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST,
                      depth=1000)
LISTEN_QOS = QoSProfile(reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.TRANSIENT_LOCAL,
                        history=HistoryPolicy.KEEP_LAST, depth=1000)


def solvable_request(request_id, mesh=CUBE):
    """Return a cube request: three fixed contacts, one free finger on the +y face."""
    return {'request_id': request_id, 'mesh_path': str(mesh),
            'fixed_contacts': [{'position': [1.0, 0.1, 0.2]}, {'position': [-1.0, -0.2, 0.1]},
                               {'position': [0.1, -1.0, -0.3]}],
            'free_faces': [{'normal': [0.0, 1.0, 0.0], 'point': [0.0, 1.0, 0.0]}],
            'friction_coefficient': 0.5, 'cone_edges': 8, 'time_budget_s': 5.0}


def no_solution_request(request_id):
    """
    Return a request with no solution that the planner cannot rule out before searching.

    Two soft contacts without torsion (``torsional_friction`` 0: a point contact's wrenches,
    each twice) are never form-closure (no torque about the line through them), but the request
    passes the count of contacts (two, one soft) and with the free finger at all four corners of
    its face at once there would be five contacts, so the planner's infeasibility screens pass
    and it searches until the budget is spent. (Two point contacts are refused before any
    search.)
    """
    return {'request_id': request_id, 'mesh_path': str(CUBE),
            'fixed_contacts': [{'position': [1.0, 0.0, 0.0]}],
            'free_faces': [{'normal': [-1.0, 0.0, 0.0], 'point': [-1.0, 0.0, 0.0]}],
            'friction_coefficient': 0.5, 'time_budget_s': 0.2, 'contact_model': 'soft',
            'torsional_friction': 0.0}


def infeasible_request(request_id):
    """Return a request no placement can solve: frictionless, nothing pushes along +y or z."""
    return {'request_id': request_id, 'mesh_path': str(CUBE),
            'fixed_contacts': [{'position': [1.0, 0.0, 0.0]}, {'position': [0.0, 1.0, 0.0]}],
            'free_faces': [{'normal': [-1.0, 0.0, 0.0], 'point': [-1.0, 0.0, 0.0]}],
            'friction_coefficient': 0.0, 'time_budget_s': 1.0}


class Harness:
    """The node under test and a probe node spinning on one executor in a background thread."""

    def __init__(self, context, namespace, overrides=None, **node_kwargs):
        params = [Parameter(k, value=v) for k, v in (overrides or {}).items()]
        self.namespace = namespace
        self.node = GraspPlannerNode(context=context, namespace=namespace,
                                     parameter_overrides=params, **node_kwargs)
        self.probe = rclpy.create_node('probe_' + uuid.uuid4().hex[:8], namespace=namespace,
                                       context=context)
        self.cond = threading.Condition()
        self.got = {'grasp_result': [], 'grasp_contacts': [], 'form_closure': [],
                    'grasp_markers': []}
        for topic, kind in (('grasp_result', String), ('grasp_contacts', PoseArray),
                            ('form_closure', Bool), ('grasp_markers', MarkerArray)):
            self.probe.create_subscription(kind, topic, self._recorder(topic), LISTEN_QOS)
        self.pub = self.probe.create_publisher(String, 'grasp_request', SEND_QOS)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        self.executor.add_node(self.probe)
        self.thread = threading.Thread(target=self.executor.spin, daemon=True)
        self.thread.start()
        assert self.wait(lambda: self.pub.get_subscription_count() > 0
                         and self.probe.count_publishers(namespace + '/grasp_result') > 0)

    def _recorder(self, topic):
        def record(msg):
            with self.cond:
                self.got[topic].append(json.loads(msg.data) if topic == 'grasp_result' else msg)
                self.cond.notify_all()
        return record

    def wait(self, predicate, timeout=TIMEOUT_S):
        """Wait until ``predicate()`` holds (re-checked on every message and every 50 ms)."""
        deadline = time.monotonic() + timeout
        with self.cond:
            while not predicate():
                left = deadline - time.monotonic()
                if left <= 0:
                    return False
                self.cond.wait(min(left, 0.05))
        return True

    def send(self, document):
        text = document if isinstance(document, str) else json.dumps(document)
        self.pub.publish(String(data=text))

    def results(self, request_id):
        return [r for r in self.got['grasp_result'] if r['request_id'] == request_id]

    def answer(self, document, request_id=None):
        """Send one request; return (result, poses, flag, markers) of its answer."""
        rid = document['request_id'] if request_id is None else request_id
        before = len(self.got['grasp_result'])
        self.send(document)
        assert self.wait(lambda: len(self.results(rid)) >= 1), f'no result for {rid!r}'
        index = [r['request_id'] for r in self.got['grasp_result']].index(rid, before)
        markers = self.node.get_parameter('publish_markers').value
        topics = ['grasp_contacts', 'form_closure'] + (['grasp_markers'] if markers else [])
        assert self.wait(lambda: all(len(self.got[t]) > index for t in topics))
        pick = [self.got[t][index] if t in topics else None
                for t in ('grasp_contacts', 'form_closure', 'grasp_markers')]
        return (self.got['grasp_result'][index], *pick)

    def close(self):
        self.executor.shutdown()
        self.thread.join(TIMEOUT_S)
        assert not self.thread.is_alive()
        self.node.destroy_node()
        self.probe.destroy_node()


@pytest.fixture
def harness_factory(ros_context, ros_namespace):
    made = []

    def make(overrides=None, **node_kwargs):
        made.append(Harness(ros_context, ros_namespace, overrides, **node_kwargs))
        return made[-1]
    yield make
    for harness in made:
        harness.close()


@pytest.fixture
def harness(harness_factory):
    return harness_factory({'allowed_mesh_dirs': [str(EXAMPLES)]})


def quat_z_axis(q):
    """Return the image of +z under the unit quaternion (x, y, z, w), written out."""
    x, y, z, w = q.x, q.y, q.z, q.w
    return np.array([2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)])


def quat_x_axis(q):
    """Return the image of +x under the unit quaternion (x, y, z, w), written out."""
    x, y, z, w = q.x, q.y, q.z, q.w
    return np.array([1 - 2 * (y * y + z * z), 2 * (x * y + w * z), 2 * (x * z - w * y)])


def assert_error(result, code, request_id):
    validate(result, 'grasp_result')
    assert result['status'] == 'error', result
    assert result['error']['code'] == code, result
    assert result['request_id'] == request_id
    assert result['form_closure'] is False and result['contacts'] == []


class FakeCache:
    """A mesh cache stand-in for plumbing tests with an injected planner."""

    def load(self, path, scale=1.0):
        raise AssertionError('the injected planner does not load meshes')


# -- the real planner ------------------------------------------------------------------------


def test_node_solvable_request_poses_match_document(harness):
    result, poses, flag, markers = harness.answer(solvable_request('solve-1'))
    validate(result, 'grasp_result')
    assert result['status'] == 'ok', result['message']
    assert flag.data is True and result['form_closure'] is True
    assert poses.header.frame_id == 'object'  # object_frame's default; the request has none
    assert len(poses.poses) == len(result['contacts']) == 4
    assert [c['role'] for c in result['contacts']] == ['fixed'] * 3 + ['free']
    for pose, c in zip(poses.poses, result['contacts']):
        p = pose.position
        np.testing.assert_allclose([p.x, p.y, p.z], c['position'], rtol=0, atol=1e-12)
        np.testing.assert_allclose(quat_z_axis(pose.orientation), c['inward_normal'], atol=1e-9)
        np.testing.assert_allclose(quat_z_axis(pose.orientation), np.negative(c['normal']),
                                   atol=1e-9)
        np.testing.assert_allclose(quat_x_axis(pose.orientation), c['lambda1_axis'], atol=1e-9)
    free = result['contacts'][3]
    assert free['position'][1] == pytest.approx(1.0) and free['inward_normal'][1] < -0.99
    assert markers.markers[0].action == Marker.DELETEALL
    assert markers.markers[0].header.stamp == poses.header.stamp  # one shared stamp
    by_ns = {m.ns: m for m in markers.markers[1:]}
    assert set(by_ns) == {'contacts', 'friction_pyramids', 'contact_regions', 'free_faces'}
    assert len(by_ns['contacts'].points) == 4
    assert len(by_ns['free_faces'].points) == 6  # the +y face of the cube: two triangles
    assert all(p.y == pytest.approx(1.0) for p in by_ns['free_faces'].points)


def test_node_markers_made_only_for_a_subscriber_and_a_late_one_gets_the_latest(
        ros_context, ros_namespace):
    """No grasp_markers subscriber: no markers are made; one that comes later gets the latest."""
    node = GraspPlannerNode(context=ros_context, namespace=ros_namespace, parameter_overrides=[
        Parameter('allowed_mesh_dirs', value=[str(EXAMPLES)])])
    made = []
    build = node._markers
    node._markers = lambda *args: made.append(args[0]['request_id']) or build(*args)
    probe = rclpy.create_node('probe_' + uuid.uuid4().hex[:8], namespace=ros_namespace,
                              context=ros_context)
    cond, got = threading.Condition(), {'result': [], 'markers': [], 'poses': []}

    def recorder(key):
        def record(msg):
            with cond:
                got[key].append(msg)
                cond.notify_all()
        return record

    def wait(predicate):
        deadline = time.monotonic() + TIMEOUT_S
        with cond:
            while not predicate() and time.monotonic() < deadline:
                cond.wait(0.05)
        return predicate()

    probe.create_subscription(String, 'grasp_result', recorder('result'), LISTEN_QOS)
    probe.create_subscription(PoseArray, 'grasp_contacts', recorder('poses'), LISTEN_QOS)
    pub = probe.create_publisher(String, 'grasp_request', SEND_QOS)
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(node)
    executor.add_node(probe)
    thread = threading.Thread(target=executor.spin, daemon=True)
    thread.start()
    try:
        assert wait(lambda: pub.get_subscription_count() > 0
                    and probe.count_publishers(ros_namespace + '/grasp_result') > 0)
        for rid in ('quiet-1', 'quiet-2'):
            pub.publish(String(data=json.dumps(solvable_request(rid))))
        assert wait(lambda: len(got['result']) == 2 and len(got['poses']) == 2)
        assert made == []  # nobody listened: no markers were made
        probe.create_subscription(MarkerArray, 'grasp_markers', recorder('markers'), LISTEN_QOS)
        assert wait(lambda: len(got['markers']) >= 1)
        assert made == ['quiet-2']  # only the latest result's, once
        markers = got['markers'][0].markers
        assert markers[0].action == Marker.DELETEALL
        assert markers[0].header.stamp == got['poses'][1].header.stamp
        assert {m.ns for m in markers[1:]} >= {'contacts', 'friction_pyramids'}
        pub.publish(String(data=json.dumps(solvable_request('loud-1'))))
        assert wait(lambda: len(got['markers']) == 2)  # a listener now: made per request
        assert made == ['quiet-2', 'loud-1']
    finally:
        executor.shutdown()
        thread.join(TIMEOUT_S)
        node.destroy_node()
        probe.destroy_node()


def test_node_request_frame_id_overrides_object_frame(harness):
    request = dict(solvable_request('frame-1'), frame_id='cube_link')
    result, poses, _, markers = harness.answer(request)
    assert result['frame_id'] == 'cube_link'
    assert poses.header.frame_id == 'cube_link'
    assert markers.markers[0].header.frame_id == 'cube_link'


def test_node_no_solution_request_flag_false_poses_empty(harness):
    result, poses, flag, markers = harness.answer(no_solution_request('nosol-1'))
    validate(result, 'grasp_result')
    assert result['status'] == 'no_solution', result
    assert result['form_closure'] is False and flag.data is False
    assert poses.poses == []
    assert [m.action for m in markers.markers] == [Marker.DELETEALL]


def test_node_infeasible_request_flag_false_poses_empty(harness):
    result, poses, flag, _ = harness.answer(infeasible_request('infeasible-1'))
    validate(result, 'grasp_result')
    assert result['status'] == 'infeasible', result
    assert flag.data is False and poses.poses == []


def test_node_malformed_json_invalid_request_empty_id(harness):
    result, poses, flag, _ = harness.answer('{"request_id": "x", ', request_id='')
    assert_error(result, 'invalid_request', '')
    assert flag.data is False and poses.poses == []


@pytest.mark.parametrize('text', ['[1, 2]', 'null', '"cube"', '{"request_id": 7}'])
def test_node_json_not_a_request_invalid_request(harness, text):
    result, *_ = harness.answer(text, request_id='')
    assert_error(result, 'invalid_request', '')


def test_node_deeply_nested_json_invalid_request_node_survives(harness):
    result, *_ = harness.answer('[' * 100000, request_id='')
    assert_error(result, 'invalid_request', '')
    result, *_ = harness.answer(solvable_request('after-nested'))
    assert result['status'] == 'ok'


def test_node_nan_json_invalid_request(harness):
    result, *_ = harness.answer('{"request_id": "nan-1", "mesh_scale": NaN}', request_id='')
    assert_error(result, 'invalid_request', '')


def test_node_schema_violation_invalid_request_id_echoed(harness):
    result, *_ = harness.answer({'request_id': 'schema-1', 'mesh_path': str(CUBE),
                                 'free_faces': [], 'colour': 'red'})
    assert_error(result, 'invalid_request', 'schema-1')


def test_node_missing_mesh_mesh_not_found(harness):
    request = dict(solvable_request('missing-1'), mesh_path=str(EXAMPLES / 'no_such.obj'))
    result, *_ = harness.answer(request)
    assert_error(result, 'mesh_not_found', 'missing-1')


def test_node_path_outside_allowed_dirs_refused(harness_factory, tmp_path):
    harness = harness_factory({'allowed_mesh_dirs': [str(tmp_path)]})
    result, *_ = harness.answer(solvable_request('outside-1'))
    assert_error(result, 'path_not_allowed', 'outside-1')


def test_node_symlink_escaping_allowed_dir_refused(harness_factory, tmp_path):
    allowed = tmp_path / 'allowed'
    allowed.mkdir()
    (allowed / 'cube.obj').symlink_to(CUBE)
    harness = harness_factory({'allowed_mesh_dirs': [str(allowed)]})
    result, *_ = harness.answer(solvable_request('link-1', mesh=allowed / 'cube.obj'))
    assert_error(result, 'path_not_allowed', 'link-1')


def test_node_urdf_object_planned(harness):
    request = json.loads((EXAMPLES / 'plan_urdf.json').read_text())
    request['mesh_path'] = str(EXAMPLES / 'block_with_handle.urdf')
    result, poses, flag, _ = harness.answer(request)
    validate(result, 'grasp_result')
    assert result['status'] == 'ok' and flag.data is True and len(poses.poses) == 4


def test_node_urdf_naming_a_mesh_outside_allowed_dirs_refused(harness_factory, tmp_path):
    (tmp_path / 'object.urdf').write_text(
        '<robot name="r"><link name="o"><collision><geometry>'
        f'<mesh filename="{CUBE}"/></geometry></collision></link></robot>')
    harness = harness_factory({'allowed_mesh_dirs': [str(tmp_path)]})
    result, *_ = harness.answer(solvable_request('urdf-out', mesh=tmp_path / 'object.urdf'))
    assert_error(result, 'path_not_allowed', 'urdf-out')


def test_node_piece_gap_parameter_is_the_requests_default(harness_factory, tmp_path):
    # two unit boxes 0.004 apart (about 1.8e-3 of the diagonal): shells at the default 1e-3
    lines = []
    for k, x in enumerate((0.0, 1.004)):
        box = np.array([[x + i, j, m] for i in (0, 1) for j in (0, 1) for m in (0, 1)], float)
        lines.append(f'o box{k}')
        lines += [f'v {a} {b} {c}' for a, b, c in box]
        quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4),
                 (1, 5, 7, 3)]
        lines += [f'f {a + 8 * k + 1} {b + 8 * k + 1} {c + 8 * k + 1} {d + 8 * k + 1}'
                  for a, b, c, d in quads]
    (tmp_path / 'apart.obj').write_text('\n'.join(lines) + '\n')
    request = {'request_id': 'gap', 'mesh_path': str(tmp_path / 'apart.obj'),
               'fixed_contacts': [{'position': [0.0, 0.5, 0.5]}, {'position': [0.5, 0.0, 0.5]},
                                  {'position': [0.5, 0.5, 0.0]}], 'free_faces': [0]}
    harness = harness_factory({'allowed_mesh_dirs': [str(tmp_path)]})
    default, *_ = harness.answer(request)
    assert any('2 separate shells' in w for w in default['warnings']), default
    assert harness.node.set_parameters([Parameter('piece_gap', value=3e-3)])[0].successful
    joined, *_ = harness.answer({**request, 'request_id': 'gap-wider'})
    assert joined['status'] != 'error', joined
    assert not any('shells' in w for w in joined['warnings']), joined['warnings']


def free_slip(result):
    return min(c['slip_radius'] for c in result['contacts'] if c['role'] == 'free')


def test_node_slip_tolerance_parameter_and_robust_objective(harness):
    plain, *_ = harness.answer(solvable_request('slip-0'))
    assert plain['status'] == 'ok' and plain['region_certificate']['kind'] == 'wrench_hull_facets'
    robust, *_ = harness.answer({**solvable_request('slip-1'), 'objective': 'robust'})
    assert robust['status'] == 'ok' and robust['quality']['objective'] == 'robust'
    assert free_slip(robust) > free_slip(plain)
    wanted = 0.5 * (free_slip(plain) + free_slip(robust))
    assert harness.node.set_parameters([Parameter('slip_tolerance', value=wanted)])[0].successful
    tolerant, *_ = harness.answer(solvable_request('slip-2'))
    assert tolerant['status'] == 'ok' and free_slip(tolerant) >= wanted
    again, *_ = harness.answer({**solvable_request('slip-3'), 'slip_tolerance': 0.0})
    assert free_slip(again) == free_slip(plain)  # the request's own field wins


def test_node_contact_regions_parameter_and_request_field(harness):
    plain, *_ = harness.answer(solvable_request('regions-0'))
    assert harness.node.set_parameters([Parameter('contact_regions', value=False)])[0].successful
    try:
        bare, *_ = harness.answer(solvable_request('regions-1'))
        asked, *_ = harness.answer({**solvable_request('regions-2'), 'contact_regions': True})
        robust, *_ = harness.answer({**solvable_request('regions-3'), 'objective': 'robust'})
    finally:
        harness.node.set_parameters([Parameter('contact_regions', value=True)])
    assert bare['status'] == 'ok' and bare['region_certificate']['kind'] == 'not_computed'
    assert [c['position'] for c in bare['contacts']] == [c['position'] for c in plain['contacts']]
    assert free_slip(bare) == 0.0
    assert asked['status'] == 'ok'  # the request's field wins over the parameter
    assert asked['region_certificate'] == plain['region_certificate']
    assert robust['status'] == 'error' and robust['error']['code'] == 'invalid_request'
    assert 'contact_regions' in robust['error']['message']


def soft_pinch_request(request_id):
    """Two fingers pinching the cube at the centres of its +x and -x faces (no model given)."""
    return {'request_id': request_id, 'mesh_path': str(CUBE),
            'fixed_contacts': [{'position': [1.0, 0.0, 0.0]}],
            'free_faces': [{'normal': [-1.0, 0.0, 0.0], 'point': [-1.0, 0.0, 0.0]}],
            'friction_coefficient': 0.5, 'cone_edges': 8, 'time_budget_s': 5.0}


def confirmed_by_reference_lp(result):
    return reference_verdict(result)


def test_node_soft_contact_request_and_parameters(harness):
    point, _, flag, _ = harness.answer({**soft_pinch_request('soft-0'), 'time_budget_s': 0.5})
    assert point['status'] != 'ok' and flag.data is False  # two point contacts: no closure
    soft, poses, flag, _ = harness.answer({**soft_pinch_request('soft-1'),
                                           'contact_model': 'soft', 'torsional_friction': 0.1})
    assert soft['status'] == 'ok', soft['message']
    assert flag.data is True and len(poses.poses) == 2
    assert [c['contact_model'] for c in soft['contacts']] == ['soft', 'soft']
    assert confirmed_by_reference_lp(soft)
    assert harness.node.set_parameters([Parameter('contact_model', value='soft'),
                                        Parameter('torsional_friction', value=0.1)])[0].successful
    by_default, *_ = harness.answer(soft_pinch_request('soft-2'))
    assert by_default['status'] == 'ok' and confirmed_by_reference_lp(by_default)
    assert {c['torsional_friction'] for c in by_default['contacts']} == {0.1}
    refused = harness.node.set_parameters([Parameter('contact_model', value='rigid')])[0]
    assert not refused.successful and 'contact_model' in refused.reason


def test_node_mesh_too_large_refused(harness_factory):
    harness = harness_factory({'allowed_mesh_dirs': [str(EXAMPLES)], 'max_mesh_bytes': 100})
    result, *_ = harness.answer(solvable_request('big-1'))
    assert_error(result, 'mesh_too_large', 'big-1')


def test_node_mesh_with_too_many_faces_refused(harness_factory):
    harness = harness_factory({'allowed_mesh_dirs': [str(EXAMPLES)], 'max_mesh_faces': 4})
    result, *_ = harness.answer(solvable_request('faces-1'))  # the cube has 12 triangles
    assert_error(result, 'mesh_too_large', 'faces-1')


def test_node_burst_beyond_queue_every_request_answered(harness_factory):
    harness = harness_factory({'allowed_mesh_dirs': [str(EXAMPLES)], 'max_queue': 4,
                               'publish_markers': False})
    ids = [f'burst-{i}' for i in range(BURST)]
    for rid in ids:
        harness.send(solvable_request(rid))
    # the outputs of one answer are published in order, but arrive on separate subscriptions:
    # wait for all of them, not only for the last topic published
    assert harness.wait(lambda: min(len(harness.got[topic]) for topic in (
        'grasp_result', 'grasp_contacts', 'form_closure')) >= BURST, timeout=120.0), \
        f'{len(harness.got["grasp_result"])} of {BURST} answered'
    by_id = {}
    for r in harness.got['grasp_result']:
        by_id.setdefault(r['request_id'], []).append(r)
    assert sorted(by_id) == sorted(ids)  # none lost, none unknown
    assert all(len(v) == 1 for v in by_id.values())  # exactly one answer each
    codes = [r['status'] if r['status'] == 'ok' else r['error']['code']
             for v in by_id.values() for r in v]
    counts = {c: codes.count(c) for c in set(codes)}
    print(f'burst of {BURST} with max_queue=4: {counts}')
    # at least the first request (solving) and 4 waiting are accepted; the rest may be busy
    assert set(counts) <= {'ok', 'busy'} and counts.get('ok', 0) >= 5 and counts.get('busy', 0)
    assert len(harness.got['grasp_contacts']) == len(harness.got['form_closure']) == BURST


def test_node_solver_processes_burst_each_answered_once_same_answers(harness_factory):
    harness = harness_factory({'allowed_mesh_dirs': [str(EXAMPLES)], 'solver_processes': 2,
                               'publish_markers': False, 'max_queue': 100})
    pids = {process.pid for process in harness.node._processes}
    assert len(pids) == 2 and os.getpid() not in pids
    ids = [f'proc-{i}' for i in range(24)]
    for rid in ids:
        harness.send(solvable_request(rid))
    assert harness.wait(lambda: len(harness.got['grasp_result']) >= len(ids), timeout=120.0)
    answers = {r['request_id']: r for r in harness.got['grasp_result']}
    assert sorted(answers) == sorted(ids) and len(harness.got['grasp_result']) == len(ids)
    expected = plan(solvable_request('proc-0'), mesh_loader=MeshCache().load)
    for rid in ids:  # the children answer as the in-thread planner does
        assert answers[rid]['status'] == 'ok'
        assert answers[rid]['contacts'] == expected['contacts']
    harness.send({'request_id': 'proc-bad', 'mesh_path': 'no/such.obj'})  # errors travel too
    assert harness.wait(lambda: harness.results('proc-bad'))
    assert harness.results('proc-bad')[0]['error']['code'] in ('mesh_not_found',
                                                              'invalid_request')


def test_node_solver_processes_is_read_only(harness_factory):
    harness = harness_factory({'allowed_mesh_dirs': [str(EXAMPLES)], 'solver_processes': 2})
    results = harness.node.set_parameters([Parameter('solver_processes', value=1)])
    assert not results[0].successful
    assert harness.node.get_parameter('solver_processes').value == 2


def test_solver_process_child_killed_mid_request_reported_and_replaced():
    process = SolverProcess()
    limits = ((str(EXAMPLES),), 1 << 20, 10_000, 64 << 20)  # PlannerSettings.mesh_limits()
    try:
        first = process.plan(solvable_request('sp-1'), {}, limits)
        assert first['status'] == 'ok'
        outcome = []
        slow = dict(no_solution_request('sp-2'), time_budget_s=30.0)
        thread = threading.Thread(target=lambda: outcome.append(_plan_or_error(process, slow,
                                                                               limits)))
        thread.start()
        time.sleep(1.0)  # the child is searching (30 s budget)
        os.kill(process.pid, signal.SIGKILL)
        thread.join(TIMEOUT_S)
        assert not thread.is_alive() and isinstance(outcome[0], SolverProcessDied)
        again = process.plan(solvable_request('sp-3'), {}, limits)  # a new child answers
        assert again['status'] == 'ok' and again['contacts'] == first['contacts']
    finally:
        process.close()
    with pytest.raises(SolverProcessDied):
        process.plan(solvable_request('sp-4'), {}, limits)


def _plan_or_error(process, document, limits):
    try:
        return process.plan(document, {}, limits)
    except SolverProcessDied as exc:
        return exc


def test_node_late_subscriber_gets_last_result(harness):
    harness.answer(solvable_request('early-1'))
    harness.answer(infeasible_request('early-2'))
    late = []
    event = threading.Event()

    def record(msg):
        late.append(json.loads(msg.data))
        event.set()
    qos = QoSProfile(reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL,
                     history=HistoryPolicy.KEEP_LAST, depth=1)
    harness.probe.create_subscription(String, 'grasp_result', record, qos)
    assert harness.wait(lambda: late and late[-1]['request_id'] == 'early-2')


# -- parameters ------------------------------------------------------------------------------


def test_node_invalid_parameter_set_rejected_with_reason(harness):
    results = harness.node.set_parameters([Parameter('cone_edges', value=2)])
    assert not results[0].successful and 'cone_edges' in results[0].reason
    results = harness.node.set_parameters([Parameter('method', value='gradient')])
    assert not results[0].successful and 'method: must be one of' in results[0].reason
    results = harness.node.set_parameters([Parameter('allowed_mesh_dirs', value=['/no/such'])])
    assert not results[0].successful and 'not an existing folder' in results[0].reason
    assert harness.node.get_parameter('cone_edges').value == 8
    assert harness.node.get_parameter('method').value == 'default'


def test_node_invalid_override_at_start_raises(ros_context, ros_namespace):
    with pytest.raises(ParameterException, match='friction_coefficient'):
        GraspPlannerNode(context=ros_context, namespace=ros_namespace,
                         parameter_overrides=[Parameter('friction_coefficient', value=-1.0)])


def test_node_defaults_that_refuse_every_request_are_rejected(harness):
    """Parameters each valid alone, together no use to a request relying on them."""
    assert harness.node.set_parameters([Parameter('slip_tolerance', value=0.01)])[0].successful
    try:
        refused = harness.node.set_parameters([Parameter('contact_regions', value=False)])[0]
        assert not refused.successful and 'slip_tolerance 0.01' in refused.reason
        assert harness.node.get_parameter('contact_regions').value is True
    finally:
        harness.node.set_parameters([Parameter('slip_tolerance', value=0.0)])
    assert harness.node.set_parameters([Parameter('contact_model', value='soft')])[0].successful
    try:
        refused = harness.node.set_parameters([Parameter('method', value='search')])[0]
        assert not refused.successful and "'search'" in refused.reason
        both = harness.node.set_parameters_atomically([Parameter('method', value='search'),
                                                       Parameter('contact_model', value='point')])
        assert both.successful  # together they hold: the values the set leaves are checked
    finally:
        harness.node.set_parameters([Parameter('method', value='default'),
                                     Parameter('contact_model', value='point')])


def test_node_combination_override_at_start_raises(ros_context, ros_namespace):
    with pytest.raises(ParameterException, match='contact_regions'):
        GraspPlannerNode(context=ros_context, namespace=ros_namespace,
                         parameter_overrides=[Parameter('slip_tolerance', value=0.1),
                                              Parameter('contact_regions', value=False)])


def test_node_parameter_change_applies_to_next_request(harness):
    ok = harness.node.set_parameters([Parameter('object_frame', value='table'),
                                      Parameter('publish_markers', value=False)])
    assert all(r.successful for r in ok)
    before = len(harness.got['grasp_markers'])
    result, poses, _, markers = harness.answer(solvable_request('param-1'))
    assert poses.header.frame_id == 'table' and markers is None
    assert len(harness.got['grasp_markers']) == before


def test_node_allowed_dirs_change_refuses_next_request(harness, tmp_path):
    result, *_ = harness.answer(solvable_request('dirs-1'))
    assert result['status'] == 'ok'
    ok = harness.node.set_parameters([Parameter('allowed_mesh_dirs', value=[str(tmp_path)]),
                                      Parameter('max_queue', value=7)])
    assert all(r.successful for r in ok)
    assert harness.node.settings.max_queue == 7 and harness.node._worker.max_queue == 7
    result, *_ = harness.answer(solvable_request('dirs-2'))  # the cached model is not reused
    assert_error(result, 'path_not_allowed', 'dirs-2')


def test_node_defaults_feed_the_planner(harness_factory):
    """The friction_coefficient parameter is the default of a request without one."""
    harness = harness_factory({'allowed_mesh_dirs': [str(EXAMPLES)],
                               'friction_coefficient': 0.0})
    request = solvable_request('mu-default')
    del request['friction_coefficient']
    result, *_ = harness.answer(request)
    validate(result, 'grasp_result')
    # 4 frictionless contacts are never form-closure (at least 7 are needed in 3-D)
    assert result['status'] in ('no_solution', 'infeasible'), result
    assert result.get('friction_coefficient', 0.0) == 0.0
    result, *_ = harness.answer(solvable_request('mu-own'))  # its own 0.5 wins
    assert result['status'] == 'ok' and result['friction_coefficient'] == 0.5


# -- plumbing, with a planner injected -------------------------------------------------------


def test_node_planner_raising_internal_error_node_survives(harness_factory):
    calls = []

    def broken(document, *, mesh_loader, defaults):
        calls.append(document['request_id'])
        if len(calls) == 1:
            raise RuntimeError('boom')
        return {'request_id': document['request_id'], 'status': 'no_solution',
                'form_closure': False, 'message': 'fake', 'contacts': [], 'warnings': [],
                'timings': {'total_s': 0.0}}
    harness = harness_factory({'allowed_mesh_dirs': [str(EXAMPLES)]}, planner=broken,
                              cache_factory=lambda settings: FakeCache())
    result, *_ = harness.answer({'request_id': 'boom-1'})
    assert_error(result, 'internal_error', 'boom-1')
    result, *_ = harness.answer({'request_id': 'boom-2'})
    assert result['status'] == 'no_solution'


def test_node_destroyed_with_waiting_and_running_requests_answers_each_once_busy(harness_factory):
    started, gate = threading.Event(), threading.Event()

    def blocking(document, *, mesh_loader, defaults):
        started.set()
        gate.wait(TIMEOUT_S)
        return {'request_id': document['request_id'], 'status': 'no_solution',
                'form_closure': False, 'message': 'fake', 'contacts': [], 'warnings': [],
                'timings': {'total_s': 0.0}}
    harness = harness_factory({'allowed_mesh_dirs': [str(EXAMPLES)]}, planner=blocking,
                              cache_factory=lambda settings: FakeCache(), stop_timeout_s=0.01)
    for i in range(3):
        harness.send({'request_id': f'wait-{i}'})
    assert started.wait(TIMEOUT_S)
    assert harness.wait(lambda: harness.node._worker.pending() == 2)
    harness.executor.remove_node(harness.node)
    harness.node.destroy_node()  # wait-0 outlasts stop_timeout_s: answered busy too
    gate.set()
    harness.node._worker.join(TIMEOUT_S)  # its late answer is dropped, not published
    assert not harness.node._worker.is_alive()
    assert harness.wait(lambda: len(harness.got['grasp_result']) >= 3)
    codes = [(r['request_id'], r['error']['code']) for r in harness.got['grasp_result']]
    assert sorted(codes) == [('wait-0', 'busy'), ('wait-1', 'busy'), ('wait-2', 'busy')]


def test_node_publish_in_executor_same_answers(harness_factory):
    harness = harness_factory({'allowed_mesh_dirs': [str(EXAMPLES)]}, publish_in='executor')
    result, poses, flag, markers = harness.answer(solvable_request('exec-1'))
    assert result['status'] == 'ok' and flag.data is True
    assert len(poses.poses) == 4 and markers.markers[0].header.stamp == poses.header.stamp


def test_client_request_python_api_returns_result(harness):
    from formclosure_ros.client import request
    result = request(solvable_request('api-1'), timeout=TIMEOUT_S, context=harness.probe.context,
                     namespace=harness.namespace)
    assert result['request_id'] == 'api-1' and result['status'] == 'ok'


def test_client_request_no_node_raises_timeout(ros_context, ros_namespace):
    from formclosure_ros.client import request
    with pytest.raises(TimeoutError, match='no grasp_planner seen'):
        request(solvable_request('api-2'), timeout=0.5, context=ros_context,
                namespace=ros_namespace)


# -- the worker alone (no ROS) ---------------------------------------------------------------


def blocking_handler():
    """Return (handle, started, gate, handled): handle blocks until gate is set."""
    started, gate, handled = threading.Event(), threading.Event(), []

    def handle(item):
        started.set()
        assert gate.wait(TIMEOUT_S)
        handled.append(item)
    return handle, started, gate, handled


def test_worker_full_queue_refuses_and_keeps_fifo_order():
    handle, started, gate, handled = blocking_handler()
    worker = RequestWorker(handle, max_queue=2).start()
    assert worker.submit('a') and started.wait(TIMEOUT_S)  # 'a' is being solved
    assert worker.submit('b') and worker.submit('c')
    assert not worker.submit('d')  # two waiting: full
    worker.set_max_queue(3)
    assert worker.submit('e') and not worker.submit('f')
    assert worker.pending() == 3
    # 'a' outlasts the timeout: handed back first, then the waiting ones in arrival order
    assert worker.stop(timeout=0.01) == ['a', 'b', 'c', 'e']
    gate.set()
    worker.join(TIMEOUT_S)
    assert handled == ['a']


def test_worker_drains_in_fifo_order():
    done, handled = threading.Event(), []

    def handle(item):
        handled.append(item)
        if len(handled) == 5:
            done.set()
    worker = RequestWorker(handle, max_queue=10).start()
    assert all(worker.submit(i) for i in range(5))
    assert done.wait(TIMEOUT_S) and handled == [0, 1, 2, 3, 4]
    assert worker.stop() == []


def test_worker_handler_raising_reported_thread_survives():
    errors, handled, done = [], [], threading.Event()

    def handle(item):
        if item == 'bad':
            raise ValueError('bad item')
        handled.append(item)
        done.set()

    def on_error(item, exc):
        errors.append((item, str(exc)))
        raise RuntimeError('the error handler fails too')
    worker = RequestWorker(handle, max_queue=4, on_error=on_error).start()
    assert worker.submit('bad') and worker.submit('good')
    assert done.wait(TIMEOUT_S)
    assert errors == [('bad', 'bad item')] and handled == ['good']
    worker.stop()


def test_worker_stop_returns_waiting_items_and_refuses_more():
    handle, started, gate, handled = blocking_handler()
    worker = RequestWorker(handle, max_queue=8).start()
    assert worker.submit(0) and started.wait(TIMEOUT_S)
    assert all(worker.submit(i) for i in (1, 2, 3))
    assert worker.stop(timeout=0.01) == [0, 1, 2, 3]  # 0 is still being solved: handed back
    assert not worker.submit(9)
    gate.set()
    worker.join(TIMEOUT_S)
    assert handled == [0] and not worker.is_alive()
    assert not worker.claim(0)  # its handler may not answer it any more


def test_worker_stop_after_handler_claimed_does_not_hand_back():
    claimed, gate = threading.Event(), threading.Event()
    worker = None

    def handle(item):
        assert worker.claim(item)
        claimed.set()
        gate.wait(TIMEOUT_S)  # still publishing when stop times out
    worker = RequestWorker(handle, max_queue=4).start()
    assert worker.submit('x') and claimed.wait(TIMEOUT_S)
    assert worker.stop(timeout=0.01) == []  # answered by its handler, not twice
    gate.set()
    worker.join(TIMEOUT_S)
