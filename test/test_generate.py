"""
Specification of ``generate``: one ``free_faces: "auto"`` request per object, run by the batch
engine (``batch.run_batch``), one line per object with its grasps or its error result.
"""

import doctest
import json
import os
from pathlib import Path

import pytest

from formclosure_core.documents import generate, schemas
from formclosure_core.documents.batch import Output, run_batch
from formclosure_core.documents.engines import ProcessEngine
from formclosure_core.errors import InvalidDocument
from reference_check import reference_verdict

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / 'examples'
OBJECTS = sorted(str(p) for p in EXAMPLES.iterdir()
                 if p.suffix in ('.obj', '.stl', '.off', '.urdf'))
CLOSED = ('cube.obj', 'cylinder.stl', 'l_block.obj', 'tetrahedron.off', 'two_boxes_overlap.obj',
          'block_with_handle.urdf')
# generous: the searches stop at their first answers, not by a loaded machine's clock
FIELDS = {'time_budget_s': 10.0}


def confirmed(result, contacts):
    """Return the reference verdict of contact documents, W rebuilt from scratch."""
    return reference_verdict(result, contacts)


def test_object_items_one_auto_request_per_object_repeats_once(tmp_path):
    items = generate.object_items(['a.obj', 'sub/../b.stl', 'a.obj'], 3, 2, FIELDS,
                                  base=str(tmp_path))
    assert [(i.key, i.index, i.source) for i in items] == [('a.obj', 0, 'a.obj'),
                                                            ('b.stl', 1, 'b.stl')]
    request = items[1].document
    assert request == {'time_budget_s': 10.0, 'request_id': 'b.stl',
                       'mesh_path': os.path.join(str(tmp_path), 'b.stl'), 'free_faces': 'auto',
                       'free_fingers': 3, 'max_grasps': 2}


@pytest.mark.parametrize('fields, fragment', [({'free_faces': [0]}, 'free_faces'),
                                              ({'mesh_path': 'x'}, 'mesh_path'),
                                              ([1, 2], 'JSON object')])
def test_object_request_refuses_fields_it_sets(fields, fragment):
    with pytest.raises(InvalidDocument, match=fragment):
        generate.object_request('cube.obj', 3, 1, fields)


def test_generate_item_urdf_in_process_grasps_confirmed():
    item, = generate.object_items([str(EXAMPLES / 'block_with_handle.urdf')], 3, 3, FIELDS)
    result = generate.generate_item(item)
    assert result['status'] == 'ok', result['message']
    assert 1 <= len(result['grasps']) <= 3
    assert all(confirmed(result, g['contacts']) for g in result['grasps'])


def test_generate_item_too_few_contacts_is_its_error_result():
    item, = generate.object_items([str(EXAMPLES / 'cube.obj')], 2, 1)
    result = generate.generate_item(item)
    assert result['error']['code'] == 'invalid_request'
    assert 'line through them' in result['error']['message']


def test_generate_examples_process_engine_one_line_per_object(tmp_path):
    paths = OBJECTS + [str(tmp_path / 'missing.obj')]
    items = generate.object_items(paths, 3, 2, FIELDS)
    out = tmp_path / 'grasps.jsonl'
    output = Output(out)
    try:
        with ProcessEngine(2) as engine:
            summary = run_batch(items, output, engine, task=generate.generate_item,
                                progress=False)
    finally:
        output.close()
    lines = [json.loads(text) for text in out.read_text().splitlines()]
    assert summary.done == len(lines) == len(paths) and not summary.interrupted
    by_key = {line['key']: line['result'] for line in lines}
    assert set(by_key) == {os.path.normpath(p) for p in paths}
    for key, result in by_key.items():
        # results made in the workers are not checked by conftest: check them here
        json.dumps(result, allow_nan=False)
        schemas.validate(result, 'grasp_result')
        assert result['request_id'] == key
        if Path(key).name in CLOSED:
            assert result['status'] == 'ok', (key, result['message'])
        for grasp in result.get('grasps', []):
            assert len(grasp['faces']) == 3 and confirmed(result, grasp['contacts'])
    assert by_key[str(tmp_path / 'missing.obj')]['error']['code'] == 'mesh_not_found'


def test_docstring_examples_run():
    assert doctest.testmod(generate).failed == 0


def test_cli_generate_plans_the_examples_and_a_urdf_object(tmp_path, capsys):
    from formclosure_core.documents.cli import main
    examples = Path(__file__).resolve().parents[1] / 'examples'
    objects = [str(examples / 'cube.obj'), str(examples / 'block_with_handle.urdf'),
               str(tmp_path / 'missing.stl')]
    out = tmp_path / 'grasps.jsonl'
    status = main(['generate', *objects, '--fingers', '3', '--grasps', '2', '--out', str(out),
                   '--workers', '1', '--order', 'input', '--no-progress',
                   '--fields', '{"friction_coefficient": 0.6}'])
    assert status == 0
    lines = [json.loads(line) for line in out.read_text().splitlines()]
    assert [line['key'] for line in lines] == objects
    for line in lines[:2]:
        assert line['result']['status'] == 'ok' and len(line['result']['grasps']) == 2
        assert line['result']['friction_coefficient'] == 0.6
    assert lines[2]['result']['error']['code'] == 'mesh_not_found'
    assert main(['generate', objects[0], '--fingers', '3', '--out', str(tmp_path / 'x.jsonl'),
                 '--fields', '[1]']) == 2
    capsys.readouterr()
