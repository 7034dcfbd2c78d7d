"""
``grasp_client REQUEST.json``: send one request to the planner node and print its result.

The client waits until the node's ``grasp_request`` subscription and ``grasp_result`` publisher
are matched (publishing right after start-up loses messages), publishes the request, waits for
the result whose ``request_id`` matches, prints the result document on stdout and a one-line
summary (status, form_closure, contacts) on stderr.

Exit status: 0 when a result came back with status ok, no_solution or infeasible; 1 when it came
back with status error; 2 on a timeout or an unreadable request file; 130 when interrupted.

From Python (rclpy initialized by the caller)::

    result = formclosure_ros.client.request(document, timeout=10.0)
"""

import argparse
import json
import sys
import time
import uuid

from formclosure_core import FormClosureError
from formclosure_core.documents.schemas import parse_json
import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.utilities import remove_ros_args
from std_msgs.msg import String

# Reliable, like the node's request subscription (which keeps all); one request at a time here.
REQUEST_QOS = QoSProfile(reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.VOLATILE,
                         history=HistoryPolicy.KEEP_LAST, depth=10)
# Volatile on purpose: the node's result publisher is transient_local, and its history could hold
# an older result with the same request_id (a reused id). We send only after our subscription has
# matched the publisher, so our own result is delivered live.
RESULT_QOS = QoSProfile(reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.VOLATILE,
                        history=HistoryPolicy.KEEP_LAST, depth=1000)
POLL_S = 0.05  # executor spin step while waiting


class GraspClient(Node):
    """
    A node that sends requests and collects results by ``request_id``.

    Parameters
    ----------
    **kwargs
        Passed to ``rclpy.node.Node`` (``context``, ``namespace``...).

    """

    def __init__(self, **kwargs):
        super().__init__('grasp_client_' + uuid.uuid4().hex[:8], **kwargs)
        self.results = {}
        self.request_pub = self.create_publisher(String, 'grasp_request', REQUEST_QOS)
        self.result_sub = self.create_subscription(String, 'grasp_result',
                                                   self.result_callback, RESULT_QOS)

    def result_callback(self, msg):
        """Keep every result document by request_id (unreadable ones are ignored)."""
        try:
            doc = json.loads(msg.data)
        except ValueError:
            return
        if isinstance(doc, dict):
            self.results[doc.get('request_id', '')] = doc

    def matched(self):
        """Return True when the planner's subscription and result publisher are both seen."""
        return (self.request_pub.get_subscription_count() > 0
                and self.result_sub.get_publisher_count() > 0)

    def send(self, document):
        """Publish a request document (dict)."""
        self.request_pub.publish(String(data=json.dumps(document)))


def spin_until(executor, predicate, deadline):
    """Spin ``executor`` until ``predicate()`` or ``time.monotonic() >= deadline``; return it."""
    while not predicate():
        left = deadline - time.monotonic()
        if left <= 0:
            return False
        executor.spin_once(timeout_sec=min(POLL_S, left))
    return True


def read_request(path):
    """
    Read a request document from a file (``-``: stdin); add a ``request_id`` when absent.

    Raises
    ------
    FormClosureError
        When the text is not JSON or not an object.
    OSError
        When the file cannot be read.

    """
    text = sys.stdin.read() if path == '-' else open(path, encoding='utf-8').read()
    document = parse_json(text)
    if not isinstance(document, dict):
        raise FormClosureError('a request document is a JSON object', code='invalid_request')
    document.setdefault('request_id', uuid.uuid4().hex)
    return document


def request(document, *, timeout, context=None, namespace=None):
    """
    Send one request and wait for its result.

    Parameters
    ----------
    document : dict
        Request document with a ``request_id``.
    timeout : float
        Seconds, for discovery and the answer together.
    context : rclpy.Context, optional
        An initialized context (default: the global one).
    namespace : str, optional
        Namespace of the planner's topics.

    Returns
    -------
    dict
        The result document.

    Raises
    ------
    TimeoutError
        Saying whether the planner was never seen or did not answer in time.

    """
    kwargs = {'context': context} if context is not None else {}
    if namespace:
        kwargs['namespace'] = namespace
    node = GraspClient(**kwargs)
    executor = SingleThreadedExecutor(context=node.context)
    executor.add_node(node)
    deadline = time.monotonic() + timeout
    try:
        if not spin_until(executor, node.matched, deadline):
            raise TimeoutError(f'no grasp_planner seen on {node.request_pub.topic_name} within '
                               f'{timeout:g} s (is it running, in this namespace and '
                               f'ROS_DOMAIN_ID?)')
        node.send(document)
        rid = document['request_id']
        if not spin_until(executor, lambda: rid in node.results, deadline):
            raise TimeoutError(f'no result for request {rid!r} within {timeout:g} s')
        return node.results[rid]
    finally:
        executor.shutdown()
        node.destroy_node()


def summary(result):
    """Return a one-line human summary of a result document."""
    contacts = result.get('contacts') or []
    parts = [f'status={result.get("status")}',
             f'form_closure={str(bool(result.get("form_closure"))).lower()}',
             f'contacts={len(contacts)}']
    for c in contacts:
        x, y, z = c['position']
        parts.append(f'[{c.get("role")} face {c.get("face")}: ({x:.4g}, {y:.4g}, {z:.4g})]')
    if result.get('status') == 'error':
        parts.append(f'error={result.get("error", {}).get("code")}')
    return ' '.join(parts)


def parse_args(argv):
    """Parse the client's own arguments (ROS arguments removed first)."""
    parser = argparse.ArgumentParser(
        prog='grasp_client',
        description='Send one grasp request to the formclosure_planner node; print the result.')
    parser.add_argument('request', help='request document (JSON file, or - for stdin)')
    parser.add_argument('--timeout', type=float, default=10.0,
                        help='seconds to wait for the node and the answer (default 10)')
    parser.add_argument('--namespace', default='', help='namespace of the planner node')
    parser.add_argument('--compact', action='store_true', help='print JSON on one line')
    return parser.parse_args(argv)


def main(args=None):
    """Run the client; return the exit status (see the module docstring)."""
    argv = sys.argv if args is None else args
    options = parse_args(remove_ros_args(argv)[1:])
    try:
        document = read_request(options.request)
    except (OSError, FormClosureError) as exc:
        print(f'grasp_client: cannot read {options.request}: {exc}', file=sys.stderr)
        return 2
    rclpy.init(args=argv)
    try:
        result = request(document, timeout=options.timeout, namespace=options.namespace)
    except TimeoutError as exc:
        print(f'grasp_client: timeout: {exc}', file=sys.stderr)
        return 2
    except (KeyboardInterrupt, ExternalShutdownException):
        return 130
    finally:
        rclpy.try_shutdown()
    print(json.dumps(result, indent=None if options.compact else 2))
    print(summary(result), file=sys.stderr)
    return 1 if result.get('status') == 'error' else 0


if __name__ == '__main__':
    sys.exit(main())
