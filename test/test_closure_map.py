"""The closure map of one free finger (documents.closure_map) and its picture."""

import json
from pathlib import Path
import sys

import numpy as np
import pytest

from formclosure_core.closure.lp import reference_closure
from formclosure_core.closure.wrench import wrench_matrix
from formclosure_core.documents import closure_map as closure_map_module
from formclosure_core.documents.closure_map import closure_map, PlotUnavailable, render
from formclosure_core.errors import InvalidParameter
from formclosure_core.geometry.object_model import load_object

ROOT = Path(__file__).resolve().parents[1]
CUBE_REQUEST = ROOT / 'examples' / 'plan_cube.json'


def cube_request(**changes):
    document = json.loads(CUBE_REQUEST.read_text())
    document['mesh_path'] = str(ROOT / 'examples' / 'cube.obj')
    document.update(changes)
    return document


@pytest.fixture(scope='module')
def cube_map():
    return closure_map(cube_request(), finger=0, resolution=25)


def test_map_cells_are_reference_lp_verdicts(cube_map):
    # rebuild a few cells' grasps by hand: the fixed contacts on their faces, the finger at the
    # cell, pyramids from each face's lambda1 axis
    request = cube_request()
    obj = load_object(request['mesh_path'], request['mesh_scale'])
    fixed = np.array([e['position'] for e in request['fixed_contacts']], dtype=float)
    fixed_faces = [obj.faces[int(i)] for i in obj.closest_point(fixed)[2]]
    face = cube_map.face
    rng = np.random.default_rng(0)
    rows, cols = np.nonzero(cube_map.inside)
    for pick in rng.choice(len(rows), size=25, replace=False):
        r, c = rows[pick], cols[pick]
        lam = np.array([cube_map.lambda1[c], cube_map.lambda2[r]])
        W = wrench_matrix(np.vstack([fixed, face.point(lam)]),
                          [f.inward_normal for f in fixed_faces] + [face.inward_normal],
                          request['friction_coefficient'], request['cone_edges'],
                          obj.center_of_mass, obj.characteristic_length,
                          [f.axes[0] for f in fixed_faces] + [face.axes[0]])
        assert reference_closure(W).form_closure == cube_map.closure[r, c]
    assert cube_map.closure.any() and not cube_map.closure.all()
    assert not (cube_map.closure & ~cube_map.inside).any()


def test_map_marks_the_answer_start_and_region(cube_map):
    assert cube_map.status == 'ok'
    np.testing.assert_allclose(cube_map.start, [2.0, 2.0])  # the paper's start: the face centre
    assert cube_map.face.contains(cube_map.answer)
    assert cube_map.region is not None and len(cube_map.region) >= 3
    assert np.all(cube_map.u[cube_map.inside] >= 0.0)


def test_render_draws_a_picture_that_is_not_blank(cube_map, tmp_path):
    import matplotlib.image
    path = tmp_path / 'map.png'
    render(cube_map, path)
    pixels = matplotlib.image.imread(path)[..., :3]
    assert pixels.shape[0] > 300 and pixels.shape[1] > 300
    colours = np.unique((pixels * 255).round().astype(int).reshape(-1, 3), axis=0)
    assert len(colours) > 50 and pixels.std() > 0.05
    green = np.array([0x9f, 0xd4, 0x9f]) / 255  # the closure region's fill
    assert np.any(np.all(np.abs(pixels - green) < 0.02, axis=-1))


def test_bad_finger_is_invalid_parameter():
    with pytest.raises(InvalidParameter, match='free finger'):
        closure_map(cube_request(), finger=1, resolution=5)


def test_without_matplotlib_a_clear_message(cube_map, tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, 'matplotlib', None)  # import matplotlib raises ImportError
    with pytest.raises(PlotUnavailable, match='plot extra'):
        render(cube_map, tmp_path / 'never.png')
    assert closure_map_module.PlotUnavailable.code == 'internal_error'


def test_cli_map_writes_the_picture(tmp_path, capsys):
    from formclosure_core.documents.cli import main
    request = tmp_path / 'cube.json'
    request.write_text(json.dumps(cube_request()))
    assert main(['map', str(request), '--finger', '0', '-o', str(tmp_path / 'map.png'),
                 '--resolution', '12']) == 0
    assert (tmp_path / 'map.png').stat().st_size > 10_000
    assert 'grid points form-closure' in capsys.readouterr().err
    assert main(['map', str(request), '--finger', '3', '-o', str(tmp_path / 'x.png')]) == 2
    assert json.loads(capsys.readouterr().out)['error']['code'] == 'invalid_parameter'
