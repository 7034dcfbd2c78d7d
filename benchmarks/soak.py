"""
Soak benchmark: the grasp planner node under a steady load for minutes.

A ``python -m formclosure_ros`` subprocess (its own namespace, ``allowed_mesh_dirs`` the bundled
examples and the decomposition fixtures) is sent ``--rate`` requests a second for
``--minutes`` minutes (default 20/s for 10 min), each published at its scheduled time
(``start + i / rate``, so a slow moment does not lower the rate). The requests cycle, in an
order drawn from ``--seed``, through

- the bundled example requests (``examples/plan_*.json``: cube, L-block, open prism,
  tetrahedron, URDF object) and the largest-faces request on some decomposition fixtures
  (``test/asset_cases.py``), all on fewer distinct objects than the node's mesh cache holds;
- bad requests, ``--bad-fraction`` of them (default 0.1): text that is not JSON, a JSON array,
  a schema violation, a mesh outside ``allowed_mesh_dirs``, a missing mesh file, an unknown face
  and a friction coefficient out of range.

Every request has a unique ``request_id`` except the unreadable ones, whose answers carry
``request_id`` ``""`` and are counted instead. After the last request the benchmark waits up to
``--drain-s`` for the answers still out. It reports

- answers lost (requests with no result; target 0) and the answers by status / error code
  (``busy`` counts as answered, and is listed);
- resident memory (VmRSS of the node process and its children, sampled every second) at the
  start, after the first minute and at the end, and the growth after the first minute
  (target <= 10 %);
- the latency (publish -> ``grasp_result`` received) median and p99 per minute of sending.

The last line is ``RESULT lost=<n> rss_start_mb=<x> rss_1min_mb=<y> rss_end_mb=<z>
rss_growth_after_1min_pct=<g> latency_median_ms=<m> latency_p99_ms=<p>``. DDS is kept on this
machine (``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` is set when absent).
"""

import argparse
import collections
import json
import os
from pathlib import Path
import signal
import subprocess
import sys
import threading
import time
import uuid

os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')  # before rclpy is imported

import numpy as np  # noqa: E402
import rclpy  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile  # noqa: E402
from rclpy.qos import ReliabilityPolicy  # noqa: E402
from std_msgs.msg import String  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / 'examples'
ASSETS = ROOT / 'test' / 'fixtures' / 'assets'
sys.path.insert(0, str(ROOT / 'test'))  # the fixtures' request is the tests' (one definition)
from asset_cases import largest_faces_request  # noqa: E402

# Decomposition fixtures that load in about 0.1 s (the tori take 0.4-1.5 s; left out so that a
# cache miss is not what is measured). With the examples' objects, 10 distinct cache entries:
# fewer than the node's 16, so after the first minute every object is cached.
ASSET_NAMES = ('bracket', 'cross', 'cup', 'l_shape', 'stairs')
SEND_QOS = QoSProfile(reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_ALL)
# Volatile: answers arrive live (we publish only after matching), none replayed from history.
LISTEN_QOS = QoSProfile(reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.VOLATILE, history=HistoryPolicy.KEEP_ALL)
MATCH_TIMEOUT_S = 30.0
UNREADABLE = object()  # marks a request whose answer has request_id ''


def parse_args(argv=None):
    """Parse the benchmark's options."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[1])
    parser.add_argument('--rate', type=float, default=20.0, help='requests per second')
    parser.add_argument('--minutes', type=float, default=10.0, help='how long to send')
    parser.add_argument('--bad-fraction', type=float, default=0.1,
                        help='fraction of bad requests mixed in')
    parser.add_argument('--drain-s', type=float, default=60.0,
                        help='how long to wait for the last answers')
    parser.add_argument('--solver-processes', type=int, default=1)
    parser.add_argument('--max-queue', type=int, default=32, help='the max_queue parameter')
    parser.add_argument('--seed', type=int, default=0)
    return parser.parse_args(argv)


def good_requests():
    """Return the valid request documents (mesh paths absolute, ids to be set per send)."""
    requests = []
    for path in sorted(EXAMPLES.glob('plan_*.json')):
        request = json.loads(path.read_text(encoding='utf-8'))
        request['mesh_path'] = str((ROOT / request['mesh_path']).resolve())
        requests.append(request)
    from formclosure_core.geometry.object_model import load_object
    for name in ASSET_NAMES:
        path = ASSETS / f'{name}_coacd.obj'
        requests.append(largest_faces_request(load_object(path), path))
    return requests


def bad_requests(good):
    """Return bad requests: JSON texts (str) and documents (dict) the node must answer."""
    base = good[0]
    return ['{"request_id": "x", not json', '[1, 2, 3]',
            {k: v for k, v in base.items() if k != 'mesh_path'},
            dict(base, mesh_path=str(Path('/') / 'etc' / 'passwd')),
            dict(base, mesh_path=str(EXAMPLES / 'no_such_mesh.obj')),
            dict(base, free_faces=[9999]),
            dict(base, friction_coefficient=-1.0)]


def schedule(count, good, bad, bad_fraction, rng):
    """Return ``count`` (request_id or UNREADABLE, text) pairs in a random order."""
    out = []
    for i in range(count):
        rid = f'soak-{i}'
        if rng.random() < bad_fraction:
            item = bad[rng.integers(len(bad))]
            if isinstance(item, str):
                out.append((UNREADABLE, item))
                continue
        else:
            item = good[rng.integers(len(good))]
        out.append((rid, json.dumps(dict(item, request_id=rid))))
    return out


class Listener:
    """A client node on its own executor thread: publishes requests, records answers."""

    def __init__(self, context, namespace):
        self.node = rclpy.create_node('soak_client_' + uuid.uuid4().hex[:8],
                                      namespace=namespace, context=context)
        self.pub = self.node.create_publisher(String, 'grasp_request', SEND_QOS)
        self.sub = self.node.create_subscription(String, 'grasp_result', self.callback,
                                                 LISTEN_QOS)
        self.lock = threading.Lock()
        self.arrived = {}       # request_id -> (perf_counter, status or error code)
        self.anonymous = []     # answers with request_id '' (unreadable requests)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        self.thread = threading.Thread(target=self.executor.spin, daemon=True)
        self.thread.start()

    def callback(self, msg):
        """Record the arrival time and outcome of an answer."""
        now = time.perf_counter()
        doc = json.loads(msg.data)
        outcome = doc['error']['code'] if doc.get('status') == 'error' else doc['status']
        with self.lock:
            if doc.get('request_id'):
                self.arrived[doc['request_id']] = (now, outcome)
            else:
                self.anonymous.append((now, outcome))

    def matched(self):
        """Return True once the node's subscription and result publisher are seen."""
        return self.pub.get_subscription_count() > 0 and self.sub.get_publisher_count() > 0

    def close(self):
        """Stop the executor thread and destroy the node."""
        self.executor.shutdown()
        self.thread.join(10.0)
        self.node.destroy_node()


def process_tree_rss_kb(pid):
    """Return the summed VmRSS (kB) of ``pid`` and its descendants (Linux ``/proc``)."""
    children = collections.defaultdict(list)
    for entry in os.listdir('/proc'):
        if entry.isdigit():
            try:
                fields = Path('/proc', entry, 'stat').read_text().rsplit(')', 1)[1].split()
            except OSError:
                continue
            children[int(fields[1])].append(int(entry))
    total, todo = 0, [pid]
    while todo:
        current = todo.pop()
        todo += children.get(current, [])
        try:
            for line in Path('/proc', str(current), 'status').read_text().splitlines():
                if line.startswith('VmRSS:'):
                    total += int(line.split()[1])
        except OSError:
            continue
    return total


class MemorySampler:
    """Sample the node's resident memory once a second on a thread."""

    def __init__(self, pid, start):
        self.pid, self.start, self.samples = pid, start, []
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self.run, daemon=True)
        self.thread.start()

    def run(self):
        """Append (seconds since start, MB) now and every second until stopped."""
        while True:
            self.samples.append((time.perf_counter() - self.start,
                                 process_tree_rss_kb(self.pid) / 1024.0))
            if self.stop.wait(1.0):
                return

    def at(self, seconds):
        """Return the first sample at or after ``seconds`` (the last one when none)."""
        later = [mb for t, mb in self.samples if t >= seconds]
        return later[0] if later else self.samples[-1][1]


def start_node(namespace, options):
    """Start the node as a subprocess; return the Popen."""
    params = {'max_queue': str(options.max_queue),
              'solver_processes': str(options.solver_processes),
              'allowed_mesh_dirs': f"['{EXAMPLES}', '{ASSETS}']"}
    args = [sys.executable, '-m', 'formclosure_ros', '--ros-args', '-r', f'__ns:={namespace}',
            '--log-level', 'warn']
    for name, value in params.items():
        args += ['-p', f'{name}:={value}']
    return subprocess.Popen(args, stderr=subprocess.DEVNULL, cwd=ROOT)


def stop_node(process):
    """Stop the node: SIGINT, then SIGTERM, then SIGKILL, never waiting forever."""
    for stop in (lambda: process.send_signal(signal.SIGINT), process.terminate, process.kill):
        if process.poll() is not None:
            return
        stop()
        try:
            process.wait(10.0)
        except subprocess.TimeoutExpired:
            pass


def send(listener, plan, rate):
    """Publish each request at its scheduled time; return (start, send times)."""
    start = time.perf_counter()
    sent = []
    for i, (_, text) in enumerate(plan):
        delay = start + i / rate - time.perf_counter()
        if delay > 0:
            time.sleep(delay)
        sent.append(time.perf_counter())
        listener.pub.publish(String(data=text))
    return start, sent


def drain(listener, plan, deadline):
    """Wait until every request is answered or ``deadline`` (perf_counter) passes."""
    named = [rid for rid, _ in plan if rid is not UNREADABLE]
    anonymous = sum(1 for rid, _ in plan if rid is UNREADABLE)
    while time.perf_counter() < deadline:
        with listener.lock:
            if (len(listener.anonymous) >= anonymous
                    and all(rid in listener.arrived for rid in named)):
                return
        time.sleep(0.1)


def latencies_by_minute(listener, plan, start, sent):
    """Return {minute: [latency s]} of the answered named requests, by minute of sending."""
    out = collections.defaultdict(list)
    for (rid, _), at in zip(plan, sent):
        if rid in listener.arrived:
            out[int((at - start) // 60)].append(listener.arrived[rid][0] - at)
    return out


def report(listener, plan, start, sent, memory):
    """Print the figures and the RESULT line."""
    named = [rid for rid, _ in plan if rid is not UNREADABLE]
    anonymous_sent = len(plan) - len(named)
    lost_named = sum(1 for rid in named if rid not in listener.arrived)
    lost = lost_named + max(0, anonymous_sent - len(listener.anonymous))
    outcomes = collections.Counter(o for _, o in listener.arrived.values())
    outcomes.update(o for _, o in listener.anonymous)
    seconds = sent[-1] - start
    print(f'sent {len(plan)} requests in {seconds:.1f} s ({len(plan) / seconds:.2f}/s), '
          f'{anonymous_sent} of them unreadable (answered with request_id "")')
    print(f'answers lost: {lost} ({lost_named} named, '
          f'{max(0, anonymous_sent - len(listener.anonymous))} unreadable)')
    print('answers by status / error code: ' + ', '.join(
        f'{k} {v}' for k, v in sorted(outcomes.items())))
    by_minute = latencies_by_minute(listener, plan, start, sent)
    print('minute  answered  latency median ms  p99 ms  rss MB (at the minute\'s end)')
    for minute in sorted(by_minute):
        values = 1e3 * np.asarray(by_minute[minute])
        print(f'{minute:6d}  {len(values):8d}  {np.median(values):17.2f}  '
              f'{np.percentile(values, 99):6.2f}  {memory.at(60 * (minute + 1)):.1f}')
    every = 1e3 * np.concatenate([np.asarray(v) for v in by_minute.values()])
    rss_start, rss_1min, rss_end = memory.samples[0][1], memory.at(60.0), memory.samples[-1][1]
    growth = 100.0 * (rss_end - rss_1min) / rss_1min
    print(f'resident memory (node and children): start {rss_start:.1f} MB, after 1 min '
          f'{rss_1min:.1f} MB, end {rss_end:.1f} MB, growth after the first minute '
          f'{growth:+.1f} % (max {max(mb for _, mb in memory.samples):.1f} MB)')
    print(f'RESULT lost={lost} rss_start_mb={rss_start:.1f} rss_1min_mb={rss_1min:.1f} '
          f'rss_end_mb={rss_end:.1f} rss_growth_after_1min_pct={growth:.1f} '
          f'latency_median_ms={np.median(every):.2f} '
          f'latency_p99_ms={np.percentile(every, 99):.2f}')
    return lost


def main(argv=None):
    """Run the soak; return 0 when no answer was lost, else 1."""
    options = parse_args(argv)
    rng = np.random.default_rng(options.seed)
    good = good_requests()
    plan = schedule(int(options.rate * options.minutes * 60), good, bad_requests(good),
                    options.bad_fraction, rng)
    print(f'{len(good)} valid request kinds, {len(bad_requests(good))} bad ones; '
          f'{options.rate:g}/s for {options.minutes:g} min; solver_processes '
          f'{options.solver_processes}, max_queue {options.max_queue}', flush=True)
    context = rclpy.Context()
    rclpy.init(context=context)
    namespace = '/soak_' + uuid.uuid4().hex[:8]
    process = start_node(namespace, options)
    listener = Listener(context, namespace)
    memory = None
    try:
        deadline = time.monotonic() + MATCH_TIMEOUT_S
        while not listener.matched():
            if time.monotonic() > deadline:
                raise TimeoutError('soak: the node was never seen')
            time.sleep(0.05)
        memory = MemorySampler(process.pid, time.perf_counter())
        start, sent = send(listener, plan, options.rate)
        drain(listener, plan, time.perf_counter() + options.drain_s)
        memory.stop.set()
    finally:
        listener.close()
        stop_node(process)
        context.try_shutdown()
    return 1 if report(listener, plan, start, sent, memory) else 0


if __name__ == '__main__':
    sys.exit(main())
