"""
Pictures of answers: the scene of a result (documents.scene), its files (documents.views: PNG,
GLB, HTML), the documents they are drawn from (documents.answers) and ``formclosure show``.
"""

import doctest
import json
import os
from pathlib import Path
import shutil
import subprocess
import sys

import numpy as np
import pytest
import trimesh

from formclosure_core.closure.lp import reference_closure
from formclosure_core.closure.wrench import wrench_matrix
from formclosure_core.documents import answers, scene as scene_module, views
from formclosure_core.documents.batch import Item, output_line, plan_item
from formclosure_core.documents.cli import main
from formclosure_core.documents.scene import build_scene, decimate, FIXED_COLOUR, FREE_COLOUR
from formclosure_core.errors import InvalidDocument, InvalidParameter
from formclosure_core.geometry.object_model import object_from_mesh

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / 'examples'
CHROMIUM_TIMEOUT_S = 120  # a cold start on a loaded 2-core machine; it takes about 4 s


def cube_request():
    document = json.loads((EXAMPLES / 'plan_cube.json').read_text())
    document['mesh_path'] = str(EXAMPLES / 'cube.obj')
    return document


@pytest.fixture(scope='module')
def cube():
    """The bundled cube request's answer (the paper's Example 1, Case II) and its object."""
    answer = answers.load_answer(cube_request())
    assert answer.result['status'] == 'ok'
    return answer


@pytest.fixture()
def request_file(tmp_path):
    path = tmp_path / 'cube.json'
    path.write_text(json.dumps(cube_request()))
    return path


def pixels_of(path):
    import matplotlib.image
    return matplotlib.image.imread(path)[..., :3]


def share_near(pixels, colour, within=0.06):
    """Return the share of pixels within ``within`` of an RGB colour in every channel."""
    return float(np.mean(np.all(np.abs(pixels - np.asarray(colour[:3])) < within, axis=-1)))


# --- the scene ----------------------------------------------------------------------------

def test_scene_has_one_sphere_cone_normal_per_contact_at_its_position(cube):
    scene = build_scene(cube.result, cube.obj)
    contacts = cube.result['contacts']
    for group in ('contacts', 'normals', 'cones'):
        parts = scene.group(group)
        assert len(parts) == len(contacts)
        for part, contact in zip(parts, contacts):
            np.testing.assert_array_equal(part.origin, contact['position'])
    roles = [part.name.split('(')[1].rstrip(')') for part in scene.group('contacts')]
    assert roles == [contact['role'] for contact in contacts] == ['fixed'] * 3 + ['free']
    colours = {part.colour for part in scene.group('contacts')}
    assert colours == {FIXED_COLOUR, FREE_COLOUR}
    sphere = scene.group('contacts')[0]
    radius = np.linalg.norm(sphere.vertices, axis=1)
    np.testing.assert_allclose(radius, radius[0])  # centred on the contact itself
    assert 0.0 < radius[0] < 0.1 * cube.obj.characteristic_length


def test_scene_pyramid_is_the_planners_friction_pyramid_outside_the_object(cube):
    # checked against the cone's definition, not pyramid_edges: each edge makes atan(mu) with
    # the inward normal, the first lies towards lambda1, and the base is outside the object
    scene = build_scene(cube.result, cube.obj)
    mu, m = cube.result['friction_coefficient'], cube.result['cone_edges']
    for part, contact in zip(scene.group('cones'), cube.result['contacts']):
        inward = np.asarray(contact['inward_normal'])
        assert np.allclose(part.vertices[0], 0.0) and len(part.vertices) == m + 1
        towards_apex = -part.vertices[1:] / np.linalg.norm(part.vertices[1:], axis=1)[:, None]
        np.testing.assert_allclose(np.arccos(towards_apex @ inward), np.arctan(mu), atol=1e-12)
        sideways = towards_apex[0] - (towards_apex[0] @ inward) * inward
        np.testing.assert_allclose(sideways / np.linalg.norm(sideways),
                                   contact['lambda1_axis'], atol=1e-12)
        _, distance, _ = cube.obj.closest_point(part.vertices[1:] + part.origin)
        assert np.all(distance > 0.1 * cube.obj.characteristic_length)


def test_scene_regions_are_the_certified_polygons_lifted_outwards(cube):
    scene = build_scene(cube.result, cube.obj)
    regions = {part.name: part for part in scene.group('regions')}
    assert len(regions) >= 1
    for index, contact in enumerate(cube.result['contacts']):
        corners = np.asarray(contact['region']['points'])
        if len(corners) < 3:
            continue
        part = regions[f'region {index}']
        lift = part.vertices + part.origin - corners  # every corner moved along the normal
        np.testing.assert_allclose(lift / np.linalg.norm(lift, axis=1)[:, None],
                                   np.tile(contact['normal'], (len(corners), 1)), atol=1e-9)
        assert part.outline and len(part.faces) == len(corners) - 2


def models_request():
    """A frictionless fixed contact, a soft and a point free finger on the cube [-1, 1]^3."""
    return {'request_id': 'models', 'mesh_path': str(EXAMPLES / 'cube.obj'),
            'center_of_mass': [0, 0, 0],
            'fixed_contacts': [{'position': [0.0, 0.3, 1.0], 'contact_model': 'frictionless'}],
            'free_faces': [{'normal': [1, 0, 0], 'point': [1, 0, 0], 'contact_model': 'soft',
                            'torsional_friction': 0.2},
                           {'normal': [-1, 0, 0], 'point': [-1, 0, 0]}],
            'friction_coefficient': 0.5, 'cone_edges': 8, 'time_budget_s': 5.0}


@pytest.fixture(scope='module')
def models():
    """The answer of ``models_request`` (frictionless, soft and point contacts) and its object."""
    answer = answers.load_answer(models_request())
    assert answer.result['status'] == 'ok', answer.result['message']
    assert [c['contact_model'] for c in answer.result['contacts']] == \
        ['frictionless', 'soft', 'point']
    return answer


def test_scene_draws_each_contact_by_its_model(models):
    scene = build_scene(models.result, models.obj)
    assert [part.name for part in scene.group('contacts')] == \
        ['contact 0 (fixed)', 'contact 1 (free)', 'contact 2 (free)']
    assert [part.name for part in scene.group('normals')] == ['normal 0', 'normal 1', 'normal 2']
    # frictionless: its normal arrow only; soft: the pyramid and a torsion ring; point: the pyramid
    assert [part.name for part in scene.group('cones')] == ['cone 1', 'cone 2']
    assert [part.name for part in scene.group('torsions')] == ['torsion 1']
    ring = scene.group('torsions')[0]
    assert ring.colour == FREE_COLOUR  # the finger's colour, opaque
    np.testing.assert_array_equal(ring.origin, models.result['contacts'][1]['position'])


def test_torsion_ring_lies_about_the_normal_outside_the_face_sized_by_gamma(models):
    scene = build_scene(models.result, models.obj)
    ring, contact = scene.group('torsions')[0], models.result['contacts'][1]
    length = models.obj.characteristic_length
    outward = np.asarray(contact['normal'])
    heights = ring.vertices @ outward
    assert np.all(heights > 0.0)  # outside the face (the ring and its two arrow heads)
    lift, tube = scene_module.TORSION_LIFT * length, scene_module.TORSION_TUBE * length
    # distance of each vertex from the circle of radius gamma = 0.2 about the normal at the lift
    radial = np.linalg.norm(ring.vertices - np.outer(heights, outward), axis=1)
    from_circle = np.hypot(radial - 0.2, heights - lift)
    assert np.count_nonzero(np.abs(from_circle - tube) < 1e-9) >= 32 * 8  # the torus
    assert np.all(from_circle <= 5.0 * tube)  # and the arrow heads on it
    # gamma below and above the drawable sizes is kept within TORSION_RADII times L
    low, high = scene_module.TORSION_RADII
    assert scene_module.torsion_radius(0.0, length) == pytest.approx(low * length)
    assert scene_module.torsion_radius(1e3, length) == pytest.approx(high * length)


def test_glb_has_a_torsions_node_and_no_cone_for_the_frictionless_contact(models, tmp_path):
    path = tmp_path / 'models.glb'
    views.write_answer_view(models.result, models.obj, path)
    loaded = trimesh.load(path, force='scene')
    children = loaded.graph.transforms.children
    assert 'torsions' in children[loaded.graph.base_frame]
    assert children['torsions'] == ['torsion 1']
    assert sorted(children['cones']) == ['cone 1', 'cone 2']


def test_png_of_models_shows_the_torsion_legend(models, tmp_path):
    pytest.importorskip('matplotlib')
    scene = build_scene(models.result, models.obj)
    labels = [handle.get_label() for handle in views._legend(scene)]
    assert 'torsional friction (soft contact)' in labels
    assert 'frictionless contact: its normal arrow only' in labels
    path = tmp_path / 'models.png'
    views.write_answer_view(models.result, models.obj, path, view=(20.0, 20.0))
    assert share_near(pixels_of(path), FREE_COLOUR) > 5e-5
    # the bundled cube's answer (point contacts only) has neither entry
    plain = build_scene(answers.load_answer(cube_request()).result,
                        answers.load_answer(cube_request()).obj)
    plain_labels = [handle.get_label() for handle in views._legend(plain)]
    assert not {'torsional friction (soft contact)',
                'frictionless contact: its normal arrow only'} & set(plain_labels)


def test_scene_title_has_status_epsilon_and_smallest_free_slip_radius(cube):
    title = build_scene(cube.result, cube.obj).title
    free = min(c['slip_radius'] for c in cube.result['contacts'] if c['role'] == 'free')
    assert title.startswith('paper-example-1-case-2: ok, ')
    assert f"epsilon {cube.result['quality']['epsilon']:.3g}" in title
    assert f'smallest free slip radius {free:.3g}' in title
    assert 'decimated' not in title


@pytest.mark.parametrize('normals, seen', [
    # a cube's +x, +y, +z and -y faces: no view sees both +y and -y
    ([[1, 0, 0], [0, 1, 0], [0, 0, 1], [0, -1, 0]], 3),
    # three directions of the upper hemisphere, and one straight down alone
    ([[1, 0, 0.2], [-0.5, 0.8, 0.3], [-0.5, -0.8, 0.3]], 3),
    ([[0, 0, -1]], 1),
    # two opposed contacts and one between them
    ([[1, 0, 0], [-1, 0, 0], [0, 0, 1]], 2),
])
def test_best_view_sees_the_most_contacts(normals, seen):
    normals = np.asarray(normals, dtype=float)
    normals /= np.linalg.norm(normals, axis=1)[:, None]
    view = scene_module.best_view(normals)
    cosines = normals @ scene_module.view_direction(view)
    assert np.sum(cosines > scene_module.FACING_COS) == seen, (view, cosines)


def test_best_view_without_contacts_is_the_default():
    assert scene_module.best_view([]) == scene_module.DEFAULT_VIEW


def test_decimate_keeps_the_bound_the_shape_and_the_winding():
    sphere = trimesh.creation.icosphere(subdivisions=5)  # 20480 triangles
    vertices, faces = decimate(np.asarray(sphere.vertices), np.asarray(sphere.faces), 2000)
    assert 500 < len(faces) <= 2000
    radius = np.linalg.norm(vertices, axis=1)
    assert np.all(np.abs(radius - 1.0) < 0.05)
    coarse = trimesh.Trimesh(vertices, faces, process=False)
    assert coarse.volume > 0.9 * sphere.volume  # still wound outwards, about the same solid


def test_decimated_picture_says_so(tmp_path):
    sphere = trimesh.creation.icosphere(subdivisions=5)
    result = {'request_id': 'ball', 'status': 'no_solution', 'contacts': []}
    scene = build_scene(result, object_from_mesh(sphere), max_triangles=3000)
    assert scene.triangles == 20480 and scene.drawn_triangles <= 3000
    assert f'{scene.drawn_triangles:,} of 20,480 triangles drawn (decimated)' in scene.title


def test_docstring_examples_run():
    from formclosure_core.documents import gallery, generate
    for module in (scene_module, answers, views, gallery, generate):
        assert doctest.testmod(module).failed == 0, module.__name__


# --- the files ----------------------------------------------------------------------------

def test_glb_loads_back_object_and_one_sphere_node_per_contact(cube, request_file, tmp_path):
    path = tmp_path / 'cube.glb'
    assert main(['show', str(request_file), '-o', str(path)]) == 0
    loaded = trimesh.load(path, force='scene')
    transform, name = loaded.graph['object']
    assert len(loaded.geometry[name].faces) == len(cube.obj.mesh.faces)
    np.testing.assert_allclose(transform, np.eye(4))
    contacts = cube.result['contacts']
    spheres = [node for node in loaded.graph.nodes_geometry if node.startswith('contact ')]
    assert sorted(spheres) == sorted(f"contact {i} ({c['role']})" for i, c in enumerate(contacts))
    for i, contact in enumerate(contacts):
        transform, _ = loaded.graph[f"contact {i} ({contact['role']})"]
        np.testing.assert_allclose(transform[:3, 3], contact['position'], rtol=0, atol=1e-9)
        np.testing.assert_allclose(transform[:3, :3], np.eye(3), atol=1e-12)
    children = loaded.graph.transforms.children
    for group in ('contacts', 'normals', 'cones', 'regions'):
        assert group in children[loaded.graph.base_frame]  # root nodes, as a viewer lists them
    assert len(children['contacts']) == len(contacts)


def test_glb_contacts_form_closure_as_drawn(cube, tmp_path):
    # the drawn grasp is the answer: W rebuilt from the GLB's contact nodes is form-closure
    path = tmp_path / 'cube.glb'
    views.write_answer_view(cube.result, cube.obj, path)
    loaded = trimesh.load(path, force='scene')
    contacts = cube.result['contacts']
    positions = [loaded.graph[f"contact {i} ({c['role']})"][0][:3, 3]
                 for i, c in enumerate(contacts)]
    W = wrench_matrix(positions, [c['inward_normal'] for c in contacts],
                      cube.result['friction_coefficient'], cube.result['cone_edges'],
                      cube.result['center_of_mass'], cube.result['characteristic_length'],
                      [c['lambda1_axis'] for c in contacts])
    assert reference_closure(W).form_closure


def test_png_is_not_blank_object_and_contact_colours_appear(request_file, tmp_path, capsys):
    path = tmp_path / 'cube.png'
    assert main(['show', str(request_file), '-o', str(path)]) == 0
    assert 'ok, epsilon' in capsys.readouterr().err
    pixels = pixels_of(path)
    assert pixels.shape[0] > 400 and pixels.shape[1] > 400
    white = np.all(pixels > 0.97, axis=-1)
    grey = (~white) & (np.ptp(pixels, axis=-1) < 0.08)  # the object: shaded grey-blue
    assert 0.25 < grey.mean() < 0.9
    assert share_near(pixels, FIXED_COLOUR) > 2e-4
    assert share_near(pixels, FREE_COLOUR) > 5e-5


def test_png_view_option_turns_the_picture(request_file, tmp_path):
    first, second = tmp_path / 'a.png', tmp_path / 'b.png'
    assert main(['show', str(request_file), '-o', str(first)]) == 0
    assert main(['show', str(request_file), '-o', str(second), '--view', '120,-40']) == 0
    a, b = pixels_of(first), pixels_of(second)
    assert a.shape == b.shape and np.mean(np.abs(a - b)) > 0.01


def test_png_without_matplotlib_names_the_extra_glb_still_works(cube, tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, 'matplotlib', None)  # import matplotlib raises ImportError
    with pytest.raises(views.PlotUnavailable, match='plot extra'):
        views.write_answer_view(cube.result, cube.obj, tmp_path / 'never.png')
    views.write_answer_view(cube.result, cube.obj, tmp_path / 'fine.glb')
    assert (tmp_path / 'fine.glb').stat().st_size > 10_000


def test_html_page_holds_everything_and_forbids_fetching(cube):
    page = views.html_page(build_scene(cube.result, cube.obj))
    assert views.OFFLINE_POLICY in page.split('</head>')[0]
    assert views.EXTERNAL.search(page) is None
    assert '<script src' not in page.lower() and 'THREE' in page  # three.js inlined
    assert 'paper-example-1-case-2: ok, epsilon' in page


def chromium_path():
    path = shutil.which('chromium') or shutil.which('chromium-browser')
    if path is None:  # a skip would prove nothing: the page is only checked in a browser
        pytest.fail('headless Chromium is needed to check the HTML page: install Debian\'s '
                    '"chromium" package (apt-get install -y chromium; .ci/run does)')
    return path


def open_in_chromium(page, tmp_path, name):
    """Return (screenshot pixels, console lines) of a page opened by file:// with no network."""
    html, shot = tmp_path / f'{name}.html', tmp_path / f'{name}.png'
    html.write_text(page, encoding='utf-8')
    command = [chromium_path(), '--headless', '--no-sandbox', '--disable-gpu',
               '--enable-unsafe-swiftshader',  # software WebGL, without a GPU
               '--disable-quic', '--no-first-run', '--disable-background-networking',
               '--disable-component-update', '--disable-sync', '--disable-extensions',
               '--host-resolver-rules=MAP * ~NOTFOUND',  # no name resolves: no network
               f'--user-data-dir={tmp_path / f"profile-{name}"}', '--enable-logging=stderr',
               '--v=0', '--virtual-time-budget=5000', '--window-size=800,600',
               f'--screenshot={shot}', html.as_uri()]
    done = subprocess.run(command, capture_output=True, text=True, timeout=CHROMIUM_TIMEOUT_S,
                          env={**os.environ, 'HOME': str(tmp_path)})
    console = [line for line in done.stderr.splitlines() if ':CONSOLE' in line]
    assert shot.exists(), done.stderr[-3000:]
    return pixels_of(shot), console


def page_problems(console):
    words = ('Uncaught', 'script error', 'Content Security Policy', 'Error creating WebGL',
             'THREE.WebGLRenderer', 'Failed to load')
    return [line for line in console if any(word in line for word in words)]


def test_html_page_in_headless_chromium_draws_the_object_offline(cube, tmp_path):
    page = views.html_page(build_scene(cube.result, cube.obj))
    pixels, console = open_in_chromium(page, tmp_path, 'cube')
    assert page_problems(console) == []
    white = np.all(pixels > 0.97, axis=-1)
    assert pixels.shape[:2] == (600, 800)
    assert 0.1 < 1.0 - white.mean() < 0.9  # the object, not a blank or a filled page
    assert share_near(pixels, (0.75, 0.77, 0.82), within=0.2) > 0.05  # the object's grey
    assert np.any(pixels[..., 2] - pixels[..., 0] > 0.3)  # the fixed contacts' blue
    # the watch works: the same page asking for an outside image is reported, and blocked
    probe = page.replace('<body>', '<body><img src="https://example.invalid/x.png">', 1)
    _, console = open_in_chromium(probe, tmp_path, 'probe')
    assert any('Content Security Policy' in line for line in page_problems(console))


# --- the documents ------------------------------------------------------------------------

def test_load_answer_from_result_with_request_or_mesh(cube):
    by_request = answers.load_answer(cube.result, request=cube_request())
    by_mesh = answers.load_answer(cube.result, mesh=str(EXAMPLES / 'cube.obj'), scale=2.0)
    for answer in (by_request, by_mesh):
        assert answer.result is cube.result
        assert len(answer.obj.mesh.faces) == len(cube.obj.mesh.faces)


def test_load_answer_refuses_a_result_on_the_wrong_object(cube):
    with pytest.raises(InvalidDocument, match='do not lie on .*cube.obj.*--scale'):
        answers.load_answer(cube.result, mesh=str(EXAMPLES / 'cube.obj'))  # scale 1, not 2
    with pytest.raises(InvalidDocument, match='does not name its object'):
        answers.load_answer(cube.result)


def test_load_answer_of_a_batch_line_finds_its_request(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / 'requests.jsonl').write_text('\n' + json.dumps(cube_request()) + '\n')
    item = Item('paper-example-1-case-2', 0, 'requests.jsonl:2', cube_request())
    line = output_line(item, plan_item(item))
    answer = answers.load_answer(line)
    assert answer.name == 'paper-example-1-case-2'
    assert answer.obj.source.endswith('cube.obj')


def test_load_answer_of_a_generate_line_uses_the_object_path(tmp_path, monkeypatch):
    from formclosure_core.documents import generate
    monkeypatch.chdir(EXAMPLES)
    item, = generate.object_items(['tetrahedron.off'], 3, 2, {'time_budget_s': 10.0})
    line = output_line(item, generate.generate_item(item))
    assert line['result']['status'] == 'ok'
    answer = answers.load_answer(line)
    assert answer.name == 'tetrahedron.off'
    assert len(build_scene(answer.result, answer.obj, grasp=1).group('contacts')) == 3
    with pytest.raises(IndexError, match='grasp 5'):
        build_scene(answer.result, answer.obj, grasp=5)


@pytest.mark.parametrize('document, fragment', [
    ({'a': 1}, 'neither a grasp_result'),
    ([1, 2], 'neither a grasp_result'),
    ({'error': {'code': 'mesh_error', 'message': 'bad'}}, 'an error document'),
])
def test_document_kind_refuses_other_documents(document, fragment):
    with pytest.raises(InvalidDocument, match=fragment):
        answers.document_kind(document)


def test_view_format_refuses_unknown_suffixes():
    with pytest.raises(InvalidParameter, match='.png, .glb, .html'):
        views.view_format('view.jpg')


# --- formclosure show: errors are documents with exit status 2 ---------------------------

def error_of(capsys):
    return json.loads(capsys.readouterr().out)['error']


def write(path, text):
    path.write_text(text)
    return str(path)


def test_cli_show_missing_or_malformed_result_is_an_error_document(cube, request_file,
                                                                   tmp_path, capsys):
    out = str(tmp_path / 'view.png')
    malformed = dict(cube.result, contacts=[dict(cube.result['contacts'][0], position='x')])
    cases = [
        ([str(tmp_path / 'missing.json')], 'invalid_request', 'cannot read'),
        ([write(tmp_path / 'bad.json', '{"status": "ok",')], 'invalid_request', 'not JSON'),
        ([write(tmp_path / 'other.json', '{"a": 1}')], 'invalid_request', 'neither'),
        ([write(tmp_path / 'malformed.json', json.dumps(malformed)), '--request',
          str(request_file)], 'invalid_request', 'contacts/0/position'),
        ([write(tmp_path / 'bare.json', json.dumps(cube.result))], 'invalid_request',
         'does not name its object'),
    ]
    for arguments, code, fragment in cases:
        assert main(['show', *arguments, '-o', out]) == 2, arguments
        error = error_of(capsys)
        assert error['code'] == code and fragment in error['message'], (arguments, error)
    assert not os.path.exists(out)


def test_cli_show_unknown_extension_and_bad_grasp(request_file, tmp_path, capsys):
    assert main(['show', str(request_file), '-o', str(tmp_path / 'view.jpg')]) == 2
    assert error_of(capsys)['code'] == 'invalid_parameter'
    assert main(['show', str(request_file), '-o', str(tmp_path / 'v.png'), '--grasp', '3']) == 2
    assert 'grasp 3' in error_of(capsys)['message']


def test_cli_show_a_request_that_fails_is_its_error(tmp_path, capsys):
    request = dict(cube_request(), mesh_path=str(tmp_path / 'nowhere.obj'))
    path = write(tmp_path / 'request.json', json.dumps(request))
    assert main(['show', path, '-o', str(tmp_path / 'view.glb')]) == 2
    assert error_of(capsys)['code'] == 'mesh_not_found'


def test_cli_show_picks_a_line_of_an_output(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    item = Item('cube', 0, 'requests.jsonl:1', cube_request())
    (tmp_path / 'requests.jsonl').write_text(json.dumps(cube_request()) + '\n')
    lines = [json.dumps(output_line(item, plan_item(item)))] * 2
    path = write(tmp_path / 'results.jsonl', '\n'.join(lines) + '\n')
    assert main(['show', path, '-o', 'view.glb']) == 2
    assert '--line' in error_of(capsys)['message']
    assert main(['show', path, '--line', '2', '-o', 'view.glb']) == 0
    assert main(['show', path, '--line', '3', '-o', 'view.glb']) == 2
    assert 'no JSON on line 3' in error_of(capsys)['message']


# --- a hand answer ------------------------------------------------------------------------

@pytest.fixture(scope='module')
def hand_answer():
    """examples/plan_hand.json's answer (the cube held by three Allegro fingers, thumb free)."""
    document = json.loads((EXAMPLES / 'plan_hand.json').read_text())
    document['mesh_path'] = str(ROOT / document['mesh_path'])
    document['hand']['urdf'] = str(ROOT / document['hand']['urdf'])
    answer = answers.load_answer(document)
    assert answer.result['status'] == 'ok' and answer.hand is not None
    return document, answer


def test_scene_of_a_hand_answer_draws_the_hand_at_its_joint_state(hand_answer):
    from formclosure_core.documents.scene import HAND_COLOUR, PAD_COLOUR
    from formclosure_core.tolerances import DEFAULT_TOLERANCES
    document, answer = hand_answer
    model, base = answer.hand
    result = answer.result
    state = result['hand_joint_state']
    q = model.full_posture(dict(zip(state['name'], state['position'])))
    scene = build_scene(result, answer.obj, hand=answer.hand)
    parts = scene.group('hand')
    pads = {part.name[len('pad '):]: part for part in parts if part.name.startswith('pad ')}
    shapes = [part for part in parts if part.name.startswith('hand ')]
    assert sorted(pads) == sorted(model.fingers) and len(pads) + len(shapes) == len(parts)
    placed = model.placed_shapes(base, q, tuple(model.fingers))
    assert len(shapes) == len(placed) > 10
    for part, (shape, pose) in zip(shapes, placed):   # each shape where FK puts it
        assert part.colour == HAND_COLOUR and part.name.split()[1] == shape.link
        np.testing.assert_allclose(part.origin, pose[:3, 3], rtol=0, atol=1e-15)
        centre = 0.5 * (part.vertices.min(axis=0) + part.vertices.max(axis=0))
        np.testing.assert_allclose(centre, 0.0, atol=1e-9)
    length = result['characteristic_length']
    for contact in result['contacts']:  # each pad sphere on its contact, outside the object
        pad, finger = pads[contact['finger_name']], model.fingers[contact['finger_name']]
        assert pad.colour == PAD_COLOUR
        radius = np.linalg.norm(pad.vertices, axis=1)
        np.testing.assert_allclose(radius, finger.tip_radius)
        np.testing.assert_allclose(pad.origin, model.pad_centres(
            contact['finger_name'], base, q[finger.joint_indices]), rtol=0, atol=1e-15)
        centre = np.add(contact['position'], finger.tip_radius * np.array(contact['normal']))
        limit = (1e-4 * finger.length if contact['role'] == 'free'
                 else DEFAULT_TOLERANCES.on_surface_distance * length)
        assert np.linalg.norm(pad.origin - centre) <= limit
    # no hand without the hand, nor for a result without a joint state
    assert build_scene(result, answer.obj).group('hand') == []
    plain = {k: v for k, v in result.items() if k != 'hand_joint_state'}
    assert build_scene(plain, answer.obj, hand=answer.hand).group('hand') == []


def test_hand_answer_glb_has_a_hand_node_and_png_shows_hand_and_pads(hand_answer, tmp_path):
    document, answer = hand_answer
    request = tmp_path / 'hand.json'
    request.write_text(json.dumps(document))
    glb = tmp_path / 'hand.glb'
    assert main(['show', str(request), '-o', str(glb)]) == 0
    loaded = trimesh.load(glb, force='scene')
    children = loaded.graph.transforms.children
    assert 'hand' in children[loaded.graph.base_frame]
    scene = build_scene(answer.result, answer.obj, hand=answer.hand)
    assert sorted(children['hand']) == sorted(part.name for part in scene.group('hand'))
    with_hand, without = tmp_path / 'hand.png', tmp_path / 'plain.png'
    views.write_answer_view(answer.result, answer.obj, with_hand, hand=answer.hand,
                            view=(-100.0, -20.0))
    views.write_answer_view(answer.result, answer.obj, without, view=(-100.0, -20.0))

    def purple_and_green(path):
        r, g, b = np.moveaxis(pixels_of(path), -1, 0)
        return np.mean((r - g > 0.05) & (b - g > 0.1)), np.mean((g - r > 0.2) & (g - b > 0.1))
    hand_purple, hand_green = purple_and_green(with_hand)
    plain_purple, plain_green = purple_and_green(without)
    assert hand_purple > 0.05 and plain_purple < 1e-3
    assert hand_green > 2e-3 and plain_green < 1e-4
