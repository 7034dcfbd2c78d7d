"""
The ROS 2 node ``formclosure_planner``: grasp requests in, contacts and results out.

Topics (relative, so namespaces and remapping apply):

- subscribes ``grasp_request`` (std_msgs/String): a request document;
- subscribes ``robot_description`` (std_msgs/String, transient local; the topic is the
  ``robot_description_topic`` parameter): the hand's URDF for requests whose ``hand`` block has
  no ``urdf``; and ``joint_states`` (sensor_msgs/JointState; ``joint_states_topic``): the
  latest value of each joint fills in what a hand block's ``joint_positions`` leaves out. Both
  are handed to the core's ``plan`` as arguments (the node only keeps the latest values);
- publishes per request, with one shared header stamp and in this order, ``grasp_contacts``
  (geometry_msgs/PoseArray), ``form_closure`` (std_msgs/Bool), ``grasp_result``
  (std_msgs/String, the result document), with a hand and status ok ``grasp_joint_state``
  (sensor_msgs/JointState: the result's ``hand_joint_state``) and, when ``publish_markers`` is
  true, ``grasp_markers`` (visualization_msgs/MarkerArray, with the fingers' pad spheres). The
  markers are made only while ``grasp_markers`` has a subscriber; one that subscribes later
  gets the latest result's markers when it matches (as transient local would give them).

The subscription callback only parses the JSON (to read ``request_id``) and queues the request;
the solver runs on ``worker.RequestWorker``'s thread (with ``solver_processes`` n > 1: n threads,
each handing its requests to its own ``solver_process.SolverProcess``). A full queue is answered
at once with error code ``busy``. Every request gets exactly one result, and no request stops the
node. Parameters are specified and validated in ``parameters``; message conversions are in
``conversions``.

Deadlines (``solver_processes`` n > 1): a child that has not answered within the request's
``time_budget_s`` plus the ``solver_grace_s`` parameter is killed and replaced, and that request
is answered ``internal_error`` ("the solver overran its budget of X s + grace Y s and was
restarted"); only that child's thread waits for the replacement, the other n - 1 keep serving,
and the next request is served as usual. With n = 1 the solve runs on a thread of the node,
which cannot be stopped from outside: there is no deadline, and a solve stuck in native code
holds up the queue (use n >= 2 where that matters).
"""

import argparse
import collections
from dataclasses import dataclass
import functools
import signal
import sys
import threading
import time
from typing import Optional

from formclosure_core import DEFAULT_TOLERANCES, FormClosureError
from formclosure_core.documents.objects import load_options
from formclosure_core.documents.plan import error_result, plan
from formclosure_core.documents.schemas import parse_json
from formclosure_ros import conversions
from formclosure_ros.parameters import (check_combination, check_parameters,
                                        default_allowed_dirs, PlannerSettings, SPEC_BY_NAME,
                                        SPECS)
from formclosure_ros.solver_process import new_mesh_cache, SolverProcess, SolverProcessDied
from formclosure_ros.worker import RequestWorker
from geometry_msgs.msg import PoseArray
import numpy as np
from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                ParameterType, SetParametersResult)
import rclpy
from rclpy.event_handler import PublisherEventCallbacks
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.logging import LoggingSeverity
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.utilities import remove_ros_args
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool, String
from visualization_msgs.msg import MarkerArray

NODE_NAME = 'formclosure_planner'

# Requests: reliable, keep all, so DDS itself never drops a burst before the executor takes it
# (the callback only parses and queues). Measured, 300 requests sent at once: keep-last 100 lost
# 200, keep-last 1000 lost none; 2000 at once: keep-last 1000 lost 966, keep-all none.
REQUEST_QOS = QoSProfile(reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.VOLATILE,
                         history=HistoryPolicy.KEEP_ALL)
# Contacts, flag, result: reliable and transient_local, so a late subscriber gets the latest
# results (the last `depth`; subscribe with depth 1 for only the newest). Deep enough that a
# subscriber keeping up with a burst loses none.
OUTPUT_QOS = QoSProfile(reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.TRANSIENT_LOCAL,
                        history=HistoryPolicy.KEEP_LAST, depth=1000)
# Markers: RViz only needs the newest array (each starts with DELETEALL).
MARKER_QOS = QoSProfile(reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.TRANSIENT_LOCAL,
                        history=HistoryPolicy.KEEP_LAST, depth=1)
# The hand's description: as robot_state_publisher publishes it (reliable, transient local,
# depth 1), so a node started later still gets it.
DESCRIPTION_QOS = QoSProfile(reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL,
                             history=HistoryPolicy.KEEP_LAST, depth=1)
# Joint states: as joint_state_publisher and hand drivers publish them (reliable, volatile).
JOINT_STATES_QOS = QoSProfile(reliability=ReliabilityPolicy.RELIABLE,
                              durability=DurabilityPolicy.VOLATILE,
                              history=HistoryPolicy.KEEP_LAST, depth=10)
MARKER_SIZE_FRACTION = conversions.MARKER_SIZE_FRACTION  # sphere diameter / L (RViz only)
STOP_TIMEOUT_S = 5.0         # how long destroy_node waits for the request being solved

_KIND_TO_TYPE = {'double': ParameterType.PARAMETER_DOUBLE,
                 'integer': ParameterType.PARAMETER_INTEGER,
                 'string': ParameterType.PARAMETER_STRING,
                 'string_array': ParameterType.PARAMETER_STRING_ARRAY,
                 'bool': ParameterType.PARAMETER_BOOL}


@dataclass(frozen=True)
class _Request:
    """A parsed request waiting for the solver."""

    document: object
    received: float  # time.perf_counter() when the callback took it


def default_cache_factory(settings, tol=DEFAULT_TOLERANCES):
    """Return a ``MeshCache`` (LRU, real path + size + mtime keys) with the settings' limits."""
    return new_mesh_cache(settings.mesh_limits(), tol)


def descriptor(spec):
    """Return the ``ParameterDescriptor`` (type, description, range) of a ``ParameterSpec``."""
    desc = ParameterDescriptor(name=spec.name, type=_KIND_TO_TYPE[spec.kind],
                               description=spec.description)
    limits = spec.limits
    if spec.kind == 'double' and limits is not None:
        desc.floating_point_range = [FloatingPointRange(
            from_value=float(limits.low), to_value=float(limits.high), step=0.0)]
    if spec.kind == 'integer' and limits is not None:
        desc.integer_range = [IntegerRange(from_value=int(limits.low), to_value=int(limits.high),
                                           step=1)]
    if spec.choices:
        desc.additional_constraints = 'one of: ' + ', '.join(spec.choices)
    desc.read_only = spec.read_only
    return desc


def request_id_of(document):
    """Return ``document['request_id']`` when it is a string, else ``''`` (any JSON value)."""
    if isinstance(document, dict) and isinstance(document.get('request_id'), str):
        return document['request_id']
    return ''


def frame_of(document, default):
    """Return the request's ``frame_id`` when it is a non-empty string, else ``default``."""
    if isinstance(document, dict) and isinstance(document.get('frame_id'), str):
        return document['frame_id'] or default
    return default


class GraspPlannerNode(Node):
    """
    The grasp planner node.

    Parameters
    ----------
    planner : callable, optional
        ``planner(document, *, mesh_loader, defaults) -> result document``; default
        ``formclosure_core.documents.plan.plan``. Injected by tests.
    cache_factory : callable, optional
        ``cache_factory(settings) -> object with .load(path, scale)``; default
        ``default_cache_factory`` (``MeshCache``). Called again when a limit changes.
    publish_in : {'worker', 'executor'}
        Publish results from the solver thread (default; serialized by a lock), or hand them to
        the executor through a guard condition.
    stop_timeout_s : float
        How long ``destroy_node`` waits for the request being solved.
    **kwargs
        Passed to ``rclpy.node.Node`` (``context``, ``namespace``, ``parameter_overrides``...).

    Raises
    ------
    rclpy.exceptions.ParameterException
        When a parameter override is invalid (the reason names the parameter).

    """

    def __init__(self, *, planner=None, cache_factory=None, publish_in='worker',
                 stop_timeout_s=STOP_TIMEOUT_S, **kwargs):
        super().__init__(NODE_NAME, **kwargs)
        if publish_in not in ('worker', 'executor'):
            raise ValueError("publish_in must be 'worker' or 'executor'")
        self._planner = planner or plan
        self._stop_timeout_s = float(stop_timeout_s)
        self._cache_factory = cache_factory or default_cache_factory
        self._state = None  # (PlannerSettings, mesh cache): replaced whole, read whole
        self._publish_lock = threading.Lock()
        self._declare_parameters()
        self._outbox = collections.deque()
        self._outbox_guard = None
        if publish_in == 'executor':
            self._outbox_guard = self.create_guard_condition(self.outbox_callback)
        self.contacts_pub = self.create_publisher(PoseArray, 'grasp_contacts', OUTPUT_QOS)
        self.closure_pub = self.create_publisher(Bool, 'form_closure', OUTPUT_QOS)
        self.result_pub = self.create_publisher(String, 'grasp_result', OUTPUT_QOS)
        self._unsent_markers = None  # the latest result's markers, made when someone subscribes
        self.markers_pub = self.create_publisher(
            MarkerArray, 'grasp_markers', MARKER_QOS,
            event_callbacks=PublisherEventCallbacks(matched=self.markers_matched_callback))
        self.joint_state_pub = self.create_publisher(JointState, 'grasp_joint_state', OUTPUT_QOS)
        self._hand_lock = threading.Lock()  # the latest description and joints, read per request
        self._robot_description = None
        self._joint_positions = {}
        self.description_sub = self.create_subscription(
            String, self.settings.robot_description_topic, self.robot_description_callback,
            DESCRIPTION_QOS)
        self.joint_states_sub = self.create_subscription(
            JointState, self.settings.joint_states_topic, self.joint_states_callback,
            JOINT_STATES_QOS)
        self._processes = self._start_solver_processes(planner)
        self._worker = RequestWorker(self._solve, max_queue=self.settings.max_queue,
                                     on_error=self._solver_failed,
                                     threads=max(1, len(self._processes))).start()
        self.request_sub = self.create_subscription(
            String, 'grasp_request', self.request_callback, REQUEST_QOS)
        self.get_logger().info(
            f'ready: {self.get_fully_qualified_name()} listening on '
            f'{self.request_sub.topic_name}, max_queue={self.settings.max_queue}, '
            f'solver_processes={self.settings.solver_processes}'
            + (f', solver_grace_s={self.settings.solver_grace_s:g}' if self._processes
               else ' (solver thread: no deadline)'))

    def _start_solver_processes(self, planner):
        """
        Return the solver child processes (none with ``solver_processes`` 1 or an injected
        ``planner``), one per solver thread; ``_solve`` hands each thread's requests to its own,
        with the deadline ``time_budget_s`` + ``solver_grace_s`` (read per request).
        """
        count = self.settings.solver_processes
        if count <= 1 or planner is not None:
            return []
        processes = [SolverProcess(f'formclosure_solver_{i}') for i in range(count)]
        self._process_of = {}  # solver thread -> its process, assigned on first use
        self._process_lock = threading.Lock()
        return processes

    def _own_process(self):
        """Return the solver process of the calling solver thread."""
        thread = threading.current_thread()
        with self._process_lock:
            if thread not in self._process_of:
                self._process_of[thread] = self._processes[len(self._process_of)]
            return self._process_of[thread]

    @property
    def settings(self):
        """Return the current ``PlannerSettings``."""
        return self._state[0]

    # -- parameters ------------------------------------------------------------------------
    def _declare_parameters(self):
        self.add_on_set_parameters_callback(self.parameters_callback)
        self.add_post_set_parameters_callback(self.post_parameters_callback)
        try:
            for spec in SPECS:
                default = default_allowed_dirs() if spec.default is None else spec.default
                self.declare_parameter(spec.name, default, descriptor(spec))
            self._apply_settings()
        except ParameterException:
            super().destroy_node()
            raise

    def parameters_callback(self, params):
        """Validate a proposed parameter set (ours only), alone and with the values it leaves."""
        changed = {p.name: p.value for p in params if p.name in SPEC_BY_NAME}
        reason = check_parameters(changed)
        if reason is None and changed:
            current = {spec.name: self.get_parameter(spec.name).value for spec in SPECS
                       if self.has_parameter(spec.name)}
            reason = check_combination({**current, **changed})
        return SetParametersResult(successful=reason is None, reason=reason or '')

    def post_parameters_callback(self, params):
        """Apply an accepted parameter set (after declaration is complete)."""
        if self._state is not None and any(p.name in SPEC_BY_NAME for p in params):
            self._apply_settings()

    def _apply_settings(self):
        settings = PlannerSettings.from_mapping(
            {spec.name: self.get_parameter(spec.name).value for spec in SPECS})
        old, cache = self._state or (None, None)
        if old is None or old.mesh_limits() != settings.mesh_limits():
            cache = self._cache_factory(settings)
        self._state = (settings, cache)
        if old is not None:
            self._worker.set_max_queue(settings.max_queue)
        self.get_logger().debug(f'settings: {settings}')

    # -- the hand's description and joints -------------------------------------------------
    def robot_description_callback(self, msg):
        """Keep the latest URDF text (it replaces the previous one)."""
        with self._hand_lock:
            self._robot_description = msg.data

    def joint_states_callback(self, msg):
        """Keep the latest position of every joint named (a message may name only some)."""
        positions = dict(zip(msg.name, (float(v) for v in msg.position)))
        with self._hand_lock:
            self._joint_positions = {**self._joint_positions, **positions}

    def hand_inputs(self, document):
        """Return ``plan``'s hand arguments for a request with a hand block, else ``{}``."""
        if not (isinstance(document, dict) and isinstance(document.get('hand'), dict)):
            return {}
        with self._hand_lock:
            return {'robot_description': self._robot_description,
                    'joint_positions': dict(self._joint_positions)}

    # -- requests --------------------------------------------------------------------------
    def request_callback(self, msg):
        """Parse a request and queue it; answer at once when unreadable or the queue is full."""
        received = time.perf_counter()
        try:
            self._accept(msg.data, received)
        except Exception as exc:  # noqa: B902 - callbacks never raise
            self.get_logger().error(f'request callback failed: {exc!r}')
            self._answer(error_result('', 'internal_error', repr(exc)), received)

    def _accept(self, text, received):
        try:
            document = parse_json(text)
        except FormClosureError as exc:
            self._answer(error_result('', exc.code, exc.message), received)
            return
        if not self._worker.submit(_Request(document, received)):
            frame = document.get('frame_id') if isinstance(document, dict) else None
            message = (f'busy: {self._worker.max_queue} requests are already waiting '
                       f'(the max_queue parameter); retry later')
            doc = error_result(request_id_of(document), 'busy', message,
                               frame if isinstance(frame, str) else None)
            self._answer(doc, received, document)

    def _solve(self, request):
        settings, cache = self._state  # one consistent snapshot
        hand = self.hand_inputs(request.document)
        try:
            if self._processes:
                result = self._own_process().plan(request.document, settings.planner_defaults(),
                                                  settings.mesh_limits(), settings.solver_grace_s,
                                                  hand)
            else:
                result = self._planner(request.document, mesh_loader=cache.load,
                                       defaults=settings.planner_defaults(), **hand)
        except SolverProcessDied as exc:  # overran its deadline (killed and restarted) or died
            self.get_logger().error(f'request {request_id_of(request.document)!r}: {exc}')
            result = error_result(request_id_of(request.document), 'internal_error', str(exc))
        except Exception as exc:  # noqa: B902 - the contract says plan never raises; be safe
            self.get_logger().error(f'planner raised: {exc!r}')
            result = error_result(request_id_of(request.document), 'internal_error',
                                  f'planner raised: {exc!r}')
        if not result.get('request_id'):
            result['request_id'] = request_id_of(request.document)
        if self._worker.claim(request):  # else shutdown has already answered it
            self._answer(result, request.received, request.document, settings, cache)

    def _solver_failed(self, request, exc):
        self.get_logger().error(f'solver thread: {exc!r}')
        doc = error_result(request_id_of(request.document), 'internal_error', repr(exc))
        if self._worker.claim(request):
            self._answer(doc, request.received, request.document)

    # -- results ---------------------------------------------------------------------------
    def _messages(self, result, document, settings, cache):
        """Return [(publisher, message or thunk)] in publish order; markers are made last."""
        frame = frame_of(document, settings.object_frame)
        header = conversions.make_header(self.get_clock().now().to_msg(), frame)
        messages = [(self.contacts_pub, conversions.contacts_to_pose_array(result, header)),
                    (self.closure_pub, conversions.closure_to_bool(result)),
                    (self.result_pub, conversions.result_to_string(result))]
        joints = conversions.joint_state_message(result, header)
        if joints is not None:
            messages.append((self.joint_state_pub, joints))
        if settings.publish_markers:
            markers = functools.partial(self._markers, result, document, header, settings, cache)
            if self.markers_pub.get_subscription_count() > 0:
                self._unsent_markers = None
                # built after the result is out: markers are for RViz and need not delay it
                messages.append((self.markers_pub, markers))
            else:  # made only if RViz subscribes later (they cost ~3.5 ms, measured)
                self._unsent_markers = markers
        return messages

    def markers_matched_callback(self, info):
        """A ``grasp_markers`` subscriber appeared: give it the latest result's markers."""
        if info.current_count_change <= 0:
            return
        markers, self._unsent_markers = self._unsent_markers, None
        if markers is None:
            return
        try:
            with self._publish_lock:
                self.markers_pub.publish(markers())
        except Exception as exc:  # noqa: B902 - callbacks never raise
            self.get_logger().warning(f'publish failed: {exc!r}')

    def _markers(self, result, document, header, settings, cache):
        doc = document if isinstance(document, dict) else {}
        mu = result.get('friction_coefficient',
                        doc.get('friction_coefficient', settings.friction_coefficient))
        edges = result.get('cone_edges', doc.get('cone_edges', settings.cone_edges))
        size, faces = marker_geometry(result, doc, cache)
        return conversions.result_to_markers(result, header, mu=mu, cone_edges=edges,
                                             size=size, face_triangles=faces,
                                             pad_radii=pad_radii(doc))

    def _answer(self, result, received, document=None, settings=None, cache=None):
        """Publish one result (all topics, one stamp), then log one info line; never raise."""
        settings = settings or self.settings
        try:
            messages = self._messages(result, document, settings, cache)
        except Exception as exc:  # noqa: B902 - a conversion bug must still get an answer
            self.get_logger().error(f'conversion failed: {exc!r}')
            result = error_result(result.get('request_id', ''), 'internal_error',
                                  f'conversion failed: {exc!r}')
            messages = self._messages(result, None, settings, None)
        if self._outbox_guard is None:
            self._publish(messages, result, received)
        else:
            self._outbox.append((messages, result, received))
            self._outbox_guard.trigger()

    def outbox_callback(self):
        """Publish the results handed over by the solver thread (``publish_in='executor'``)."""
        while self._outbox:
            self._publish(*self._outbox.popleft())

    def _publish(self, messages, result, received):
        try:
            with self._publish_lock:  # keep one request's messages together and in order
                for publisher, message in messages:
                    publisher.publish(message() if callable(message) else message)
        except Exception as exc:  # noqa: B902 - e.g. the context is shutting down
            self.get_logger().warning(f'publish failed: {exc!r}')
        self._log(result, received)

    def _log(self, result, received):
        logger = self.get_logger()
        rid, status = result.get('request_id', ''), result.get('status')
        if logger.is_enabled_for(LoggingSeverity.INFO):  # the lines are made only when shown
            ms = 1e3 * (time.perf_counter() - received)
            code = result.get('error', {}).get('code') if status == 'error' else None
            logger.info(f'request {rid!r}: {status}{" " + code if code else ""} in {ms:.1f} ms')
        if logger.is_enabled_for(LoggingSeverity.DEBUG):
            logger.debug(f'request {rid!r}: {result.get("message", "")} '
                         f'timings={result.get("timings")}')

    def destroy_node(self):
        """
        Stop the solver, answer what is left ``busy``, then destroy the node.

        Left are the waiting requests and, when it outlasts ``stop_timeout_s``, the request being
        solved (its late answer is then dropped: every request is answered exactly once).
        """
        worker = getattr(self, '_worker', None)
        if worker is not None:
            left = worker.stop(self._stop_timeout_s)
            for process in getattr(self, '_processes', ()):
                process.close()  # a request still in a child is among ``left``
            self._outbox_guard = None  # the executor is gone: publish from here
            self.outbox_callback()
            for request in left:
                doc = error_result(request_id_of(request.document), 'busy',
                                   'busy: the node is shutting down')
                self._answer(doc, request.received, request.document)
        return super().destroy_node()


def marker_geometry(result, document, cache):
    """
    Return ``(size, face_triangles)`` for the markers of one result.

    ``size`` is ``MARKER_SIZE_FRACTION`` times the object's characteristic length (from the
    cached object model, else the contacts' spread); ``face_triangles`` maps free face index to
    its triangles, or is ``None`` when the model cannot be had.
    """
    points = np.array([c['position'] for c in result.get('contacts') or []], dtype=float)
    spread = float(np.ptp(points, axis=0).max()) if len(points) > 1 else 1.0
    model = None
    if cache is not None and result.get('status') == 'ok' and 'mesh_path' in document:
        try:
            scale, options = load_options(document)
            model = cache.load(document['mesh_path'], scale, **options)
        except Exception:  # noqa: B902 - markers are best effort; the result is already made
            model = None
    length = (result.get('characteristic_length')
              or getattr(model, 'characteristic_length', None) or spread)
    return MARKER_SIZE_FRACTION * length, _face_triangles(model, result)


def pad_radii(document):
    """Return ``{finger: pad radius in mesh units}`` of a request's hand block (``{}`` without)."""
    hand = document.get('hand') if isinstance(document, dict) else None
    if not isinstance(hand, dict) or not isinstance(hand.get('fingers'), dict):
        return {}
    scale = hand.get('scale', 1.0)
    radii = {}
    for name, finger in hand['fingers'].items():
        try:
            radii[name] = float(finger['tip_radius']) * float(scale)
        except (KeyError, TypeError, ValueError):
            continue
    return radii


def _face_triangles(model, result):
    """Return ``{face index: (k, 3, 3) float}`` of the faces holding free contacts."""
    if model is None:
        return None
    faces = {c['face'] for c in result.get('contacts') or [] if c.get('role') == 'free'}
    triangles = model.mesh.triangles
    return {f: triangles[model.faces[f].triangles] for f in faces if 0 <= f < len(model.faces)}


def _raise_keyboard_interrupt(signum, frame):
    raise KeyboardInterrupt


def install_signal_handlers():
    """
    Make SIGINT and SIGTERM raise ``KeyboardInterrupt`` in the main thread.

    Installed before ``rclpy.init`` (whose own handlers chain to them): the stock pattern hung on
    SIGTERM, and on SIGINT when a script started the node in the background with SIGINT ignored.
    """
    signal.signal(signal.SIGINT, signal.default_int_handler)
    signal.signal(signal.SIGTERM, _raise_keyboard_interrupt)


def parse_args(argv):
    """Parse the node's own command line (``--help`` only; ROS arguments removed first)."""
    lines = [f'  {s.name} ({s.kind}, default '
             f'{default_allowed_dirs() if s.default is None else s.default!r}): {s.description}'
             for s in SPECS]
    parser = argparse.ArgumentParser(
        prog='grasp_planner', formatter_class=argparse.RawDescriptionHelpFormatter,
        description='The formclosure_planner node: grasp_request (std_msgs/String) in; '
                    'grasp_contacts, form_closure, grasp_result, grasp_markers out.',
        epilog='parameters (--ros-args -p NAME:=VALUE):\n' + '\n'.join(lines))
    return parser.parse_args(remove_ros_args(argv)[1:])


def main(args=None):
    """
    Run the node until SIGINT or SIGTERM; return the exit status.

    Returns
    -------
    int
        0 after a clean stop, 2 when the parameters are invalid.

    """
    parse_args(sys.argv if args is None else args)
    install_signal_handlers()
    rclpy.init(args=args)
    node: Optional[GraspPlannerNode] = None
    executor = SingleThreadedExecutor()
    status = 0
    try:
        node = GraspPlannerNode()
        executor.add_node(node)
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except ParameterException as exc:
        print(f'grasp_planner: invalid parameters: {exc}', file=sys.stderr)
        status = 2
    finally:
        executor.shutdown()
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return status


if __name__ == '__main__':
    sys.exit(main())
