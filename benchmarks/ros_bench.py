"""
ROS benchmark: request -> result round trip and burst throughput of the grasp planner node.

The problem is a cached-mesh, one-free-finger request: ``--problem paper`` (default) is
``examples/plan_cube.json`` (the paper's example 1, case 2: the default method's boundary
descent moves the finger off the u-optimal start); ``--problem quick`` is a cube request whose
u-optimal start is already form-closure, so that the planner's time is small beside the ROS
plumbing; ``--request FILE`` reads any other.
In the same run it measures

1. the same problem solved in-process (``formclosure_core.documents.plan.plan`` with a warm
   ``MeshCache``): the baseline, alternated with
2. the round trip through ROS, one request at a time: a client publishes on ``grasp_request``
   and waits for the ``grasp_result`` with its ``request_id``. The node runs in this process on
   its own executor thread (``--node inprocess``) or as a ``python -m formclosure_ros``
   subprocess (``--node subprocess``);
3. throughput under a burst: ``--burst`` requests published at once, ``max_queue`` large enough
   to hold them, timed from the first publish to the last result; ``--solver-processes N``
   sets the node's ``solver_processes`` (N solver child processes; 1: its solver thread).

ROS overhead per request = round trip minus the node's own ``timings.total_s`` for that request
(robust to the machine's load, which changes solve times); the median of the paired differences
round trip minus in-process solve is printed beside it.
The last line is ``RESULT ros_overhead_median_ms=<x> ros_overhead_p95_ms=<y> burst_rps=<z>``.
Run with DDS kept on this machine: ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` is set here when
absent, and a ``ROS_DOMAIN_ID`` of its own is advised.
"""

import argparse
import json
import os
from pathlib import Path
import subprocess
import sys
import threading
import time
import uuid

os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')  # before rclpy is imported

import numpy as np  # noqa: E402
import rclpy  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.logging import LoggingSeverity  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile  # noqa: E402
from rclpy.qos import ReliabilityPolicy  # noqa: E402
from std_msgs.msg import String  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SEND_QOS = QoSProfile(reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST,
                      depth=1000)
LISTEN_QOS = QoSProfile(reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.TRANSIENT_LOCAL,
                        history=HistoryPolicy.KEEP_LAST, depth=1000)
QUICK_REQUEST = {
    'request_id': 'quick', 'mesh_path': 'examples/cube.obj',
    'fixed_contacts': [{'position': [1.0, 0.1, 0.2]}, {'position': [-1.0, -0.2, 0.1]},
                       {'position': [0.1, -1.0, -0.3]}],
    'free_faces': [{'normal': [0.0, 1.0, 0.0], 'point': [0.0, 1.0, 0.0]}],
    'friction_coefficient': 0.5, 'cone_edges': 8, 'time_budget_s': 5.0}
MATCH_TIMEOUT_S = 30.0
ANSWER_TIMEOUT_S = 60.0


def parse_args(argv=None):
    """Parse the benchmark's options."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[1])
    parser.add_argument('--problem', choices=('paper', 'quick'), default='paper')
    parser.add_argument('--request', help='request file (overrides --problem)')
    parser.add_argument('--requests', type=int, default=500, help='round trips timed')
    parser.add_argument('--warmup', type=int, default=20)
    parser.add_argument('--burst', type=int, default=500, help='requests in the burst')
    parser.add_argument('--node', choices=('inprocess', 'subprocess'), default='inprocess')
    parser.add_argument('--publish-in', choices=('worker', 'executor'), default='worker')
    parser.add_argument('--markers', action='store_true', help='publish_markers:=true')
    parser.add_argument('--planner', choices=('real', 'replay'), default='real',
                        help='replay: the in-process node answers with one precomputed result '
                             '(isolates the ROS plumbing: overhead and throughput)')
    parser.add_argument('--seed', type=int, default=0, help='options.seed of the request')
    parser.add_argument('--solver-processes', type=int, default=1,
                        help='the solver_processes parameter (1: the solver thread)')
    return parser.parse_args(argv)


def load_request(options):
    """Return the request; its mesh path made absolute (the node may run elsewhere)."""
    if options.request is None and options.problem == 'quick':
        request = dict(QUICK_REQUEST)
    else:
        path = options.request or str(ROOT / 'examples' / 'plan_cube.json')
        with open(path, encoding='utf-8') as handle:
            request = json.load(handle)
    mesh = Path(request['mesh_path'])
    request['mesh_path'] = str(mesh if mesh.is_absolute() else (ROOT / mesh).resolve())
    request.setdefault('options', {})['seed'] = options.seed
    return request


def percentile_ms(values, q):
    """Return the q-th percentile of seconds, in milliseconds."""
    return 1e3 * float(np.percentile(np.asarray(values, dtype=float), q))


def local_planner(request):
    """Return ``solve(request_id) -> seconds``: ``plan`` in this process with a warm cache."""
    from formclosure_core.geometry.mesh_cache import MeshCache
    from formclosure_core.documents.plan import plan
    cache = MeshCache(allowed_dirs=[str(Path(request['mesh_path']).parent)])

    def solve(request_id):
        start = time.perf_counter()
        status = plan(dict(request, request_id=request_id), mesh_loader=cache.load)['status']
        if status != 'ok':
            raise RuntimeError(f'benchmark: in-process status {status}, expected ok')
        return time.perf_counter() - start
    return solve


class Client:
    """A client node on its own executor thread that records results by request_id."""

    def __init__(self, context, namespace):
        self.node = rclpy.create_node('bench_client_' + uuid.uuid4().hex[:8],
                                      namespace=namespace, context=context)
        self.pub = self.node.create_publisher(String, 'grasp_request', SEND_QOS)
        self.node.create_subscription(String, 'grasp_result', self.callback, LISTEN_QOS)
        self.arrived = {}
        self.cond = threading.Condition()
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        self.thread = threading.Thread(target=self.executor.spin, daemon=True)
        self.thread.start()

    def callback(self, msg):
        now = time.perf_counter()
        doc = json.loads(msg.data)
        with self.cond:
            self.arrived[doc['request_id']] = (now, doc)
            self.cond.notify_all()

    def wait(self, predicate, timeout):
        deadline = time.monotonic() + timeout
        with self.cond:
            while not predicate():
                left = deadline - time.monotonic()
                if left <= 0:
                    raise TimeoutError('benchmark: no answer in time')
                self.cond.wait(min(left, 0.01))  # also re-checks graph predicates

    def matched(self):
        return (self.pub.get_subscription_count() > 0
                and self.node.count_publishers(self.node.get_namespace() + '/grasp_result') > 0)

    def close(self):
        self.executor.shutdown()
        self.thread.join(10.0)
        self.node.destroy_node()


def round_trips(client, request, count, warmup, solve):
    """
    Time ``count`` round trips, one request at a time, each paired with an in-process solve.

    Returns
    -------
    dict of lists
        ``trip`` (publish -> result received), ``inside`` (the node's ``timings.total_s``),
        ``local`` (the in-process ``plan``) in seconds, and ``status``.

    """
    out = {'trip': [], 'inside': [], 'local': [], 'status': []}
    for i in range(warmup + count):
        local = solve(f'local-{i}')  # alternated, so both see the same machine load
        rid = f'rt-{i}'
        text = json.dumps(dict(request, request_id=rid))
        start = time.perf_counter()
        client.pub.publish(String(data=text))
        client.wait(lambda: rid in client.arrived, ANSWER_TIMEOUT_S)
        arrived, doc = client.arrived[rid]
        if i >= warmup:
            out['trip'].append(arrived - start)
            out['inside'].append(doc['timings']['total_s'])
            out['local'].append(local)
            out['status'].append(doc['status'])
    return out


def burst(client, request, count):
    """Publish ``count`` requests at once; return (seconds to the last result, status counts)."""
    ids = [f'burst-{i}' for i in range(count)]
    texts = [json.dumps(dict(request, request_id=rid)) for rid in ids]
    start = time.perf_counter()
    for text in texts:
        client.pub.publish(String(data=text))
    client.wait(lambda: all(rid in client.arrived for rid in ids), ANSWER_TIMEOUT_S + count)
    last = max(client.arrived[rid][0] for rid in ids)
    codes = [client.arrived[rid][1]['status'] if client.arrived[rid][1]['status'] != 'error'
             else client.arrived[rid][1]['error']['code'] for rid in ids]
    return last - start, {c: codes.count(c) for c in sorted(set(codes))}


def replay_planner(request):
    """Return a planner that answers every request with one precomputed result, instantly."""
    from formclosure_core.geometry.mesh_cache import MeshCache
    from formclosure_core.documents.plan import plan
    cache = MeshCache(allowed_dirs=[str(Path(request['mesh_path']).parent)])
    text = json.dumps(plan(request, mesh_loader=cache.load))

    def replay(document, *, mesh_loader, defaults):
        start = time.perf_counter()
        result = json.loads(text)
        result['request_id'] = document['request_id']
        result['timings'] = {'total_s': time.perf_counter() - start}
        return result
    return replay


def start_node(options, context, namespace, max_queue, request):
    """Start the planner (in this process or as a subprocess); return a stop function."""
    params = {'max_queue': max_queue, 'publish_markers': options.markers,
              'allowed_mesh_dirs': [str(ROOT / 'examples')],
              'solver_processes': options.solver_processes}
    if options.node == 'subprocess':
        if options.planner != 'real':
            raise SystemExit('--planner replay needs --node inprocess')
        args = [sys.executable, '-m', 'formclosure_ros', '--ros-args', '-r',
                f'__ns:={namespace}', '--log-level', 'warn']
        for name, value in params.items():
            shown = f"['{value[0]}']" if isinstance(value, list) else str(value).lower()
            args += ['-p', f'{name}:={shown}']
        process = subprocess.Popen(args, stderr=subprocess.DEVNULL)
        return lambda: (process.terminate(), process.wait(10.0))
    from formclosure_ros.node import GraspPlannerNode
    planner = replay_planner(request) if options.planner == 'replay' else None
    node = GraspPlannerNode(context=context, namespace=namespace, publish_in=options.publish_in,
                            planner=planner,
                            parameter_overrides=[Parameter(k, value=v)
                                                 for k, v in params.items()])
    node.get_logger().set_level(LoggingSeverity.WARN)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    thread = threading.Thread(target=executor.spin, daemon=True)
    thread.start()

    def stop():
        executor.shutdown()
        thread.join(10.0)
        node.destroy_node()
    return stop


def report(trips, burst_s, counts, count_burst):
    """Print the measurements, ratios and the RESULT line."""
    trip, inside, local = (np.asarray(trips[k]) for k in ('trip', 'inside', 'local'))
    overhead = trip - inside
    for name, values in (('in-process plan (warm cache)', local), ('ROS round trip', trip),
                         ('node-side plan (total_s)', inside), ('ROS overhead', overhead)):
        print(f'{name:30s} median {percentile_ms(values, 50):8.3f} ms, '
              f'p95 {percentile_ms(values, 95):8.3f} ms')
    print(f'over {len(trip)} requests (statuses {sorted(set(trips["status"]))}); ROS overhead '
          f'= round trip - the node\'s own total_s for that request')
    print(f'round trip / in-process solve (medians) {np.median(trip) / np.median(local):.3f}x; '
          f'round trip - in-process solve: median of paired differences '
          f'{percentile_ms(trip - local, 50):.3f} ms')
    rps = count_burst / burst_s
    print(f'burst of {count_burst}: {burst_s:.3f} s to the last result, {rps:.1f} requests/s, '
          f'{counts}; one in-process solver would manage {1.0 / np.median(local):.1f}/s')
    print(f'RESULT ros_overhead_median_ms={percentile_ms(overhead, 50):.3f} '
          f'ros_overhead_p95_ms={percentile_ms(overhead, 95):.3f} burst_rps={rps:.1f}')


def main(argv=None):
    """Run the benchmark; return 0."""
    options = parse_args(argv)
    request = load_request(options)
    solve = local_planner(request)
    print(f'problem: {options.request or options.problem}; planner {options.planner}; '
          f'node {options.node}, solver_processes {options.solver_processes}, '
          f'publish_in {options.publish_in}, markers {options.markers}')
    context = rclpy.Context()
    rclpy.init(context=context)
    namespace = '/bench_' + uuid.uuid4().hex[:8]
    stop = start_node(options, context, namespace, max(options.burst, 1) + 1, request)
    client = Client(context, namespace)
    try:
        client.wait(client.matched, MATCH_TIMEOUT_S)
        trips = round_trips(client, request, options.requests, options.warmup, solve)
        burst_s, counts = burst(client, request, options.burst)
    finally:
        client.close()
        stop()
        context.try_shutdown()
    report(trips, burst_s, counts, options.burst)
    return 0


if __name__ == '__main__':
    sys.exit(main())
