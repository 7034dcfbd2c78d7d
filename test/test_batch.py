"""
Specification of ``formclosure batch``: items, keys, the output file, resume, both engines.

One local Ray (2 CPUs, no dashboard) serves the whole module: it is started by the first test
that needs it and shut down after the last (a start costs seconds). The process engine's pools
are spawned per test. Items bounded by their work budget give the same lines with both cores
kept busy by two busy loops (started and killed by the test) as on a quiet machine, under both
engines.
"""

import contextlib
import doctest
import json
import os
from pathlib import Path
import signal
import subprocess
import sys
import time

import pytest

from conftest import stop_process
from formclosure_core.budget import Budget
from formclosure_core.documents import batch, engines, schemas
from formclosure_core.documents.batch import Item, Output, plan_item, read_items, run_batch
from formclosure_core.documents.cli import main
from formclosure_core.documents.engines import Failure, ProcessEngine, RayEngine
from formclosure_core.errors import InvalidDocument

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / 'examples'
DIE = 'die'  # request_id that makes kill_on_die kill its worker
SIGINT_ITEMS = 150
SIGINT_AFTER_LINES = 5
TIMEOUT_S = 120.0


@pytest.fixture(scope='module')
def ray_local():
    """Start one local Ray for this module (2 CPUs, no dashboard); shut it down after."""
    import logging
    import ray
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False,
             logging_level=logging.WARNING)
    # The workers cannot import this test module by name; its functions travel by value.
    ray.cloudpickle.register_pickle_by_value(sys.modules[__name__])
    yield ray
    ray.shutdown()


def example_requests():
    """Return the bundled example requests (absolute mesh paths), one per file."""
    requests = []
    for path in sorted(EXAMPLES.glob('plan_*.json')):
        document = json.loads(path.read_text())
        document['mesh_path'] = str(ROOT / document['mesh_path'])
        if 'urdf' in document.get('hand', {}):
            document['hand']['urdf'] = str(ROOT / document['hand']['urdf'])
        requests.append(document)
    return requests


def write_lines(path, lines):
    """Write JSON-lines: dicts as JSON, strings as they are."""
    path.write_text(''.join((json.dumps(x) if isinstance(x, dict) else x) + '\n'
                            for x in lines))
    return path


def read_output(path):
    """Return the output lines (dicts); every line must be a JSON object ending in a newline."""
    text = Path(path).read_text()
    assert text == '' or text.endswith('\n')
    return [json.loads(line) for line in text.splitlines()]


def by_key(lines):
    """Return {key: line} without timings (the only field that differs between runs)."""
    out = {}
    for line in lines:
        line = json.loads(json.dumps(line))
        line['result'].pop('timings')
        out[line['key']] = line
    assert len(out) == len(lines), 'a key appears twice'
    return out


def mixed_input(tmp_path):
    """Return a JSON-lines file: the examples, a repeated request_id, bad lines, a blank line."""
    requests = example_requests()
    twice = dict(requests[0], request_id='twice')
    return write_lines(tmp_path / 'requests.jsonl',
                       requests + [twice, twice, '{"request_id": "x", not json', '', '[1, 2]'])


class InlineEngine:
    """An engine that runs the task in this process, in order (for the file logic alone)."""

    name = 'inline'

    def __init__(self, interrupt_after=None):
        self.interrupt_after, self.aborted = interrupt_after, False

    def run(self, task, items):
        for count, item in enumerate(items):
            if count == self.interrupt_after:
                raise KeyboardInterrupt
            yield item, task(item)

    def abort(self):
        self.aborted = True


def kill_on_die(item):
    """Plan the item, but kill this worker process when its request_id is ``DIE``."""
    if isinstance(item.document, dict) and item.document.get('request_id') == DIE:
        os.kill(os.getpid(), signal.SIGKILL)
    return plan_item(item)


def test_read_items_keys_unique_request_ids_else_file_and_line(tmp_path):
    path = mixed_input(tmp_path)
    items = read_items([str(path)])
    keys = [item.key for item in items]
    ids = [r['request_id'] for r in example_requests()]
    assert keys[:len(ids)] == ids
    # the repeated id and the unreadable lines are keyed by file and line (one is blank)
    n = len(ids)
    assert keys[n:] == [f'{path}:{line}' for line in (n + 1, n + 2, n + 3, n + 5)]
    assert [item.index for item in items] == list(range(len(items)))


def test_read_items_folder_files_in_path_order_unreadable_file_is_an_error_item(tmp_path):
    (tmp_path / 'b').mkdir()
    (tmp_path / 'b' / 'one.json').write_text(json.dumps({'request_id': 'one'}))
    write_lines(tmp_path / 'a.jsonl', [{'request_id': 'two'}, {'request_id': 'three'}])
    (tmp_path / 'c.json').symlink_to(tmp_path / 'missing.json')  # dangling: cannot be read
    (tmp_path / 'notes.txt').write_text('not an input')
    items = read_items([str(tmp_path)])
    assert [item.key for item in items] == ['two', 'three', 'one', str(tmp_path / 'c.json')]
    assert items[-1].document is None and 'cannot read' in items[-1].error


def test_read_items_relative_mesh_path_taken_against_base(tmp_path):
    path = write_lines(tmp_path / 'r.jsonl', [{'request_id': 'r', 'mesh_path': 'cube.obj'}])
    (item,) = read_items([str(path)], base=str(EXAMPLES))
    assert item.document['mesh_path'] == str(EXAMPLES / 'cube.obj')


def test_read_items_missing_input_raises():
    with pytest.raises(InvalidDocument, match='no such file'):
        read_items(['no_such_requests.jsonl'])


def test_plan_item_unreadable_item_is_invalid_request_result():
    result = plan_item(Item('k', 0, 'f.jsonl:3', error='f.jsonl:3: not JSON'))
    schemas.validate(result, 'grasp_result')
    assert result['error'] == {'code': 'invalid_request', 'message': 'f.jsonl:3: not JSON'}


def test_run_batch_writes_one_complete_result_line_per_item(tmp_path):
    items = read_items([str(mixed_input(tmp_path))])
    output = Output(tmp_path / 'out.jsonl')
    summary = run_batch(items, output, InlineEngine(), progress=False)
    output.close()
    lines = read_output(tmp_path / 'out.jsonl')
    assert [line['key'] for line in lines] == [item.key for item in items]
    for line, item in zip(lines, items):
        schemas.validate(line['result'], 'grasp_result')
        assert (line['index'], line['source']) == (item.index, item.source)
    oks = len(example_requests()) + 2  # every example, and the repeated one twice
    assert summary.outcomes == {'ok': oks, 'invalid_request': 2} and not summary.interrupted


def test_output_existing_file_refused_without_resume_or_overwrite(tmp_path):
    path = write_lines(tmp_path / 'out.jsonl', [{'key': 'a'}])
    with pytest.raises(InvalidDocument, match='--resume'):
        Output(path)
    Output(path, overwrite=True).close()
    assert path.read_text() == ''


def test_resume_removes_torn_last_line_and_plans_only_missing_items(tmp_path):
    items = read_items([str(mixed_input(tmp_path))])
    path = tmp_path / 'out.jsonl'
    output = Output(path)
    run_batch(items, output, InlineEngine(interrupt_after=3), progress=False)
    output.close()
    with open(path, 'a') as handle:
        handle.write('{"key": "torn", "res')  # a write cut short
    output = Output(path, resume=True)
    summary = run_batch(items, output, InlineEngine(), progress=False)
    output.close()
    lines = read_output(path)
    assert sorted(line['key'] for line in lines) == sorted(item.key for item in items)
    assert summary.skipped == 3 and summary.done == len(items) - 3


def test_resume_refuses_a_corrupt_line_before_the_last(tmp_path):
    path = write_lines(tmp_path / 'out.jsonl', ['garbage', {'key': 'a'}])
    with pytest.raises(InvalidDocument, match='out.jsonl:1'):
        Output(path, resume=True)


def test_run_batch_interrupted_keeps_finished_lines_and_aborts_engine(tmp_path):
    items = read_items([str(mixed_input(tmp_path))])
    output, engine = Output(tmp_path / 'out.jsonl'), InlineEngine(interrupt_after=4)
    summary = run_batch(items, output, engine, progress=False)
    output.close()
    assert summary.interrupted and engine.aborted and summary.done == 4
    assert len(read_output(tmp_path / 'out.jsonl')) == 4


def test_sort_output_puts_lines_in_input_order(tmp_path):
    path = write_lines(tmp_path / 'out.jsonl', [{'key': k, 'index': i}
                                                for k, i in (('c', 2), ('a', 0), ('b', 1))])
    batch.sort_output(path)
    assert [line['key'] for line in read_output(path)] == ['a', 'b', 'c']


def test_failure_line_holds_a_worker_died_or_internal_error_result():
    item = Item('k', 0, 'f.jsonl:1', {'request_id': 'k'})
    died = batch.output_line(item, Failure('worker_died', 'the worker process died'))
    raised = batch.output_line(item, Failure('task_raised', 'ValueError: x'))
    for line, code in ((died, 'worker_died'), (raised, 'internal_error')):
        schemas.validate(line['result'], 'grasp_result')
        assert 'failure' not in line and line['result']['request_id'] == 'k'
        assert line['result']['error']['code'] == code
        assert batch.outcome_of(line) == code
    assert raised['result']['error']['message'] == 'task_raised: ValueError: x'


def test_cli_batch_process_and_ray_engines_match_item_by_item(tmp_path, ray_local):
    path = mixed_input(tmp_path)
    outputs = {}
    for engine in ('process', 'ray'):
        out = tmp_path / f'{engine}.jsonl'
        status = main(['batch', str(path), '--out', str(out), '--workers', '2',
                       '--engine', engine, '--order', 'input'])
        assert status == 0
        outputs[engine] = read_output(out)
    assert [line['index'] for line in outputs['process']] == list(range(len(read_items([str(
        path)]))))
    assert by_key(outputs['process']) == by_key(outputs['ray'])
    assert ray_local.is_initialized()  # the engine reused this Ray, and left it running


@pytest.mark.parametrize('engine_name', ['process', 'ray'])
def test_engine_worker_killed_reports_its_item_and_batch_goes_on(tmp_path, engine_name,
                                                                 request):
    engine = ProcessEngine(2)
    if engine_name == 'ray':
        request.getfixturevalue('ray_local')
        engine = RayEngine(2)
    requests = example_requests()
    items = read_items([str(write_lines(tmp_path / 'r.jsonl', requests[:3] + [
        dict(requests[0], request_id=DIE)] + requests[3:]))])
    output = Output(tmp_path / 'out.jsonl')
    with engine:
        summary = run_batch(items, output, engine, task=kill_on_die, progress=False)
    output.close()
    lines = {line['key']: line for line in read_output(tmp_path / 'out.jsonl')}
    assert sorted(lines) == sorted(item.key for item in items)
    assert lines[DIE]['result']['error']['code'] == 'worker_died'
    assert summary.outcomes == {'ok': len(requests), 'worker_died': 1}


# generate items that end three ways: answers (cylinder, 38 units), the work budget (the L-block
# at this friction needs more than 40 units) and a proof (tetrahedron, 28 units); small objects
# and a small budget keep a Ray worker at niceness 15 beside two busy loops to seconds
BUSY_OBJECTS = ('cylinder.stl', 'l_block.obj', 'tetrahedron.off')
BUSY_FIELDS = '{"friction_coefficient": 0.05, "work_budget": 40}'


@contextlib.contextmanager
def busy_cores(count=2):
    """Keep ``count`` cores busy meanwhile: that many busy-loop processes, killed after."""
    loops = [subprocess.Popen([sys.executable, '-c', 'while True: pass']) for _ in range(count)]
    try:
        yield
    finally:
        for loop in loops:
            loop.kill()
            loop.wait()


def generated(tmp_path, engine, name):
    """Run ``formclosure generate`` on ``BUSY_OBJECTS``; return its lines by key, no timings."""
    out = tmp_path / f'{name}.jsonl'
    status = main(['generate', *(str(EXAMPLES / o) for o in BUSY_OBJECTS), '--fingers', '3',
                   '--grasps', '2', '--fields', BUSY_FIELDS, '--out', str(out), '--workers', '2',
                   '--engine', engine, '--no-progress'])
    assert status == 0
    return by_key(read_output(out))


@pytest.mark.parametrize('engine', ['process', 'ray'])
def test_cli_generate_busy_machine_gives_the_quiet_machines_lines(tmp_path, engine, request):
    if engine == 'ray':
        request.getfixturevalue('ray_local')
    quiet = generated(tmp_path, engine, 'quiet')
    with busy_cores():
        busy = generated(tmp_path, engine, 'busy')
    assert busy == quiet
    results = {Path(key).name: line['result'] for key, line in quiet.items()}
    assert results['cylinder.stl']['status'] == 'ok'
    assert len(results['cylinder.stl']['grasps']) == 2
    assert results['tetrahedron.off']['status'] == 'infeasible'
    limited = results['l_block.obj']
    units = limited['face_choice']['work_units']
    assert limited['status'] == 'no_solution' and units >= 40
    assert limited['message'].endswith(f'the work budget ended the search after {units} units')


def budget_clock_name(item):
    """Return the name of the clock a search budget started in this task reads."""
    return Budget.start(1.0).clock.__name__


@pytest.mark.parametrize('engine_name', ['process', 'ray'])
def test_engine_items_budgets_read_the_workers_cpu_time(engine_name, request):
    engine = ProcessEngine(1)
    if engine_name == 'ray':
        request.getfixturevalue('ray_local')
        engine = RayEngine(1)
    with engine:
        outcomes = [value for _, value in engine.run(budget_clock_name, ['a', 'b'])]
    assert outcomes == ['process_time', 'process_time']
    assert budget_clock_name(None) == 'perf_counter'  # the caller's own budgets: the wall clock


def test_cli_batch_sigint_keeps_valid_lines_and_resume_completes(tmp_path):
    request = example_requests()[0]
    path = write_lines(tmp_path / 'r.jsonl', [dict(request, request_id=f'r{i}')
                                              for i in range(SIGINT_ITEMS)])
    out = tmp_path / 'out.jsonl'
    command = [sys.executable, '-m', 'formclosure_core', 'batch', str(path), '--out', str(out),
               '--workers', '1']
    process = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                               text=True)
    deadline = time.monotonic() + TIMEOUT_S
    while (not out.exists() or out.read_text().count('\n') < SIGINT_AFTER_LINES) \
            and process.poll() is None and time.monotonic() < deadline:
        time.sleep(0.02)
    code, sig = stop_process(process, signal.SIGINT)
    stderr = process.stderr.read()
    assert (code, sig) == (130, signal.SIGINT) and 'Traceback' not in stderr, stderr
    kept = read_output(out)
    assert SIGINT_AFTER_LINES <= len(kept) < SIGINT_ITEMS
    finished = subprocess.run(command + ['--resume'], capture_output=True, text=True,
                              timeout=TIMEOUT_S)
    assert finished.returncode == 0, finished.stderr
    lines = by_key(read_output(out))
    assert sorted(lines) == sorted(f'r{i}' for i in range(SIGINT_ITEMS))
    assert all(line['result']['status'] == 'ok' for line in lines.values())


@pytest.mark.parametrize('module', [batch, engines])
def test_docstring_examples_run(module):
    results = doctest.testmod(module)
    assert results.attempted > 0 and results.failed == 0
