"""
Files of a scene: a PNG picture, a glTF scene (GLB) or a self-contained HTML page.

``write_view(scene, path)`` picks the format by the file's suffix:

- ``.png``: matplotlib's 3-D axes (the ``plot`` extra, imported when first used, never needed
  by the other formats), drawn off-screen (Agg) from the scene's view. Every triangle of the
  scene goes into one ``Poly3DCollection``, which matplotlib sorts by depth (the painter's
  algorithm): with the object's large triangles subdivided first, a contact in front of a face is
  drawn after it. Meshes above ``PICTURE.triangles`` triangles are decimated by ``build_scene``
  (``max_triangles``), which the title says;
- ``.glb``: trimesh's glTF exporter. Root nodes ``object`` (the mesh) and ``contacts``,
  ``normals``, ``cones``, ``torsions``, ``regions`` and, with a hand, ``hand`` (empty nodes whose
  children are one part each, e.g. ``contact 2 (free)``), so a viewer's outline lists them; each
  part's node carries its placement (a contact sphere's translation is the contact position, in
  double precision), materials are glTF PBR colours, translucent ones blended; a camera looks
  from the scene's view;
- ``.html``: trimesh's viewer page (``trimesh.viewer.notebook.scene_to_html``: three.js, its glTF
  loader and trackball controls inlined in the page, the GLB inlined as base64), with the title
  line added. It fetches nothing when opened: ``html_page`` refuses a page that would load a
  script, a style sheet or an image from elsewhere (a future trimesh might).
"""

from dataclasses import dataclass
import html
import re

import numpy as np

from formclosure_core.documents.closure_map import PlotUnavailable
from formclosure_core.documents.scene import build_scene, FIXED_COLOUR, FREE_COLOUR
from formclosure_core.documents.scene import HAND_COLOUR, NORMAL_COLOUR, PAD_COLOUR
from formclosure_core.documents.scene import view_direction
from formclosure_core.errors import FormClosureError, InvalidParameter

SUFFIXES = ('.png', '.glb', '.html')
PNG_SIZE, PNG_DPI = (7.2, 6.0), 110
EDGE_WIDTH = 0.5           # points
REGION_RIM = 0.006         # fraction of L: the outline of a region in a PNG
# fractions of L (``_part_triangles``)
DEPTH_BIAS = {'regions': 0.06, 'torsions': 0.06, 'contacts': 0.09}
LIGHT_TILT = (20.0, 15.0)  # degrees: the light comes from the camera, turned up and left
CAMERA_FOV = 45.0          # degrees, vertical
CAMERA_LINE = 'camera=gltf.cameras[0];'  # in trimesh's page (4.6 to 5.2)
# The browser itself refuses every request from the page but to the data it holds inline: no
# scripts, styles, images or connections from elsewhere (the page's scene is a data: URL).
OFFLINE_POLICY = ('<meta http-equiv="Content-Security-Policy" content="default-src \'none\'; '
                  "script-src 'unsafe-inline'; style-src 'unsafe-inline'; img-src data: blob:; "
                  'connect-src data: blob:">')
EXTERNAL = re.compile(r'''(src|href)\s*=\s*["']?\s*(https?:|//)''', re.IGNORECASE)


@dataclass(frozen=True)
class Detail:
    """
    How finely a PNG is drawn.

    Attributes
    ----------
    triangles : int
        The object's triangles in the picture: a finer mesh is decimated to this many
        (``build_scene``'s ``max_triangles``; the title says so), and a coarser one's large
        triangles are split up to this many.
    max_edge : float
        Fraction of L: object triangles longer than this are split (as far as ``triangles``
        allows), so that the depth sort puts a contact in front of the face it sits on.

    """

    triangles: int = 20000
    max_edge: float = 0.08


PICTURE = Detail()
TILE = Detail(triangles=3000, max_edge=0.16)  # a gallery's tiles


def view_format(path):
    """
    Return the format of an output file by its suffix (``png``, ``glb`` or ``html``).

    Raises
    ------
    InvalidParameter
        For any other suffix.

    Examples
    --------
    >>> view_format('cube.GLB')
    'glb'

    """
    lower = str(path).lower()
    for suffix in SUFFIXES:
        if lower.endswith(suffix):
            return suffix[1:]
    raise InvalidParameter(f'{path}: unknown output format, the file name must end in '
                           f'{", ".join(SUFFIXES)}')


def write_answer_view(result, obj, path, *, name=None, grasp=0, view=None, hand=None):
    """
    Draw one grasp of a result on its object into ``path`` (format by suffix); return the scene.

    A PNG's object is decimated above ``PICTURE.triangles``; GLB and HTML files keep every
    triangle. The parameters are ``scene.build_scene``'s.

    Raises
    ------
    InvalidParameter
        An unknown suffix, a grasp the result does not have, a file that cannot be written.
    PlotUnavailable
        A PNG without matplotlib.

    """
    limit = PICTURE.triangles if view_format(path) == 'png' else None
    try:
        scene = build_scene(result, obj, grasp=grasp, name=name, view=view, max_triangles=limit,
                            hand=hand)
    except IndexError as exc:
        raise InvalidParameter(str(exc)) from None
    write_view(scene, path)
    return scene


def write_view(scene, path):
    """
    Write a ``Scene`` to ``path`` in the format its suffix names (see the module docstring).

    Raises
    ------
    InvalidParameter
        An unknown suffix, or a file that cannot be written.
    PlotUnavailable
        A PNG without matplotlib.

    """
    kind = view_format(path)
    try:
        if kind == 'png':
            render_png(scene, path)
        elif kind == 'glb':
            with open(path, 'wb') as handle:
                handle.write(glb_bytes(scene))
        else:
            with open(path, 'w', encoding='utf-8') as handle:
                handle.write(html_page(scene))
    except OSError as exc:
        raise InvalidParameter(f'cannot write {path}: {exc.strerror or exc}') from None


# --- PNG (matplotlib) ---------------------------------------------------------------------

def pyplot():
    """
    Return ``matplotlib.pyplot`` on the Agg backend (files only, no display).

    Raises
    ------
    PlotUnavailable
        Naming the ``plot`` extra, when matplotlib is not installed.

    """
    try:
        import matplotlib
    except ImportError:
        raise PlotUnavailable("PNG pictures need matplotlib: install the plot extra (pip "
                              "install '.[plot]' in the project, or pip install matplotlib); "
                              '.glb and .html files do not') from None
    matplotlib.use('Agg')  # the same on a robot, a server and in CI
    import matplotlib.pyplot as plt
    return plt


def render_png(scene, path, size=PNG_SIZE, dpi=PNG_DPI):
    """
    Draw a scene into a PNG file: the title line on top, a legend of the colours below.

    Raises
    ------
    PlotUnavailable
        When matplotlib is not installed.

    """
    plt = pyplot()
    figure = plt.figure(figsize=size, dpi=dpi)
    try:
        axes = figure.add_axes((0.0, 0.05, 1.0, 0.89), projection='3d')
        draw_scene(axes, scene, PICTURE)
        figure.text(0.5, 0.975, scene.title, ha='center', va='center', fontsize=8)
        if scene.group('contacts'):
            handles = _legend(scene)  # in two rows at most: 4 columns fit the picture's width
            figure.legend(handles=handles, loc='lower center', ncol=min(4, -(-len(handles) // 2)),
                          fontsize=7, frameon=False)
        figure.savefig(path)
    finally:
        plt.close(figure)


def _legend(scene):
    """Return the legend's handles: the roles and contact models the scene has, the regions."""
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch
    names = [part.name for part in scene.group('contacts')]
    handles = [Line2D([], [], marker='o', linestyle='none', color=colour[:3], label=label)
               for role, colour, label in (('(fixed)', FIXED_COLOUR, 'fixed contact'),
                                           ('(free)', FREE_COLOUR, 'free finger'))
               if any(name.endswith(role) for name in names)]
    if scene.group('cones'):
        handles.append(Patch(facecolor=(0.6, 0.6, 0.6, 0.3), edgecolor=(0.4, 0.4, 0.4),
                             label='friction pyramid (inward normal: arrow)'))
    if scene.group('torsions'):
        handles.append(Line2D([], [], marker='$\\circlearrowleft$', linestyle='none',
                              color=(0.3, 0.3, 0.3), label='torsional friction (soft contact)'))
    if len(scene.group('cones')) < len(scene.group('contacts')):
        handles.append(Line2D([], [], color=NORMAL_COLOUR[:3], label='frictionless contact: '
                              'its normal arrow only'))
    if scene.group('regions'):
        handles.append(Patch(facecolor=(0.8, 0.8, 0.8), edgecolor=(0.4, 0.4, 0.4),
                             label='certified region'))
    if scene.group('hand'):
        handles.append(Patch(facecolor=HAND_COLOUR, edgecolor=HAND_COLOUR[:3],
                             label='hand at its joint targets'))
        handles.append(Line2D([], [], marker='o', linestyle='none', color=PAD_COLOUR[:3],
                              label='finger pad'))
    return handles


def draw_scene(axes, scene, detail=PICTURE, zoom=1.4):
    """
    Draw a scene into matplotlib 3-D axes, orthographic, from the scene's view.

    Every triangle goes into one ``Poly3DCollection``, sorted by depth as a whole (matplotlib
    sorts within a collection, and collections only as wholes).
    """
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection
    eye = view_direction(scene.view)
    light = view_direction((scene.view[0] + LIGHT_TILT[1], scene.view[1] + LIGHT_TILT[0]))
    triangles, faces, edges = [], [], []
    for part in scene.parts:
        if part.outline and _normal(part.vertices) @ eye < 0.0:
            continue  # a region on a face turned away: its depth bias must not lift it over
        part_triangles, part_faces, part_edges = _part_triangles(part, scene.length, eye, light,
                                                                 detail)
        triangles.append(part_triangles)
        faces.append(part_faces)
        edges.append(part_edges)
    # triangles only and one line width: polygons of mixed sizes become masked arrays, which
    # leave seams, and matplotlib reorders the colours by depth but not a list of widths
    collection = Poly3DCollection(np.concatenate(triangles), facecolors=np.vstack(faces),
                                  edgecolors=np.vstack(edges), linewidths=EDGE_WIDTH,
                                  zsort='average')
    axes.add_collection3d(collection)
    low, high = scene.bounds()
    centre, half = 0.5 * (low + high), 0.5 * float(np.max(high - low))
    for axis, c in zip('xyz', centre):
        getattr(axes, f'set_{axis}lim')(c - half, c + half)
    axes.set_box_aspect((1.0, 1.0, 1.0), zoom=zoom)
    axes.set_proj_type('ortho')
    axes.view_init(elev=scene.view[1], azim=scene.view[0])
    axes.set_axis_off()


def _part_triangles(part, length, eye, light, detail):
    """Return ``(triangles (n, 3, 3), face colours (n, 4), edge colours (n, 4))`` of a part."""
    colour = np.asarray(part.colour, dtype=float)
    # Moved towards the camera, which an orthographic picture does not show, so that the depth
    # sort draws a region or a contact's sphere over the object's triangles around it.
    vertices = part.vertices + part.origin + DEPTH_BIAS.get(part.group, 0.0) * length * eye
    faces = part.faces
    if part.group == 'object':
        vertices, faces = _split_large(vertices, faces, detail.max_edge * length,
                                       detail.triangles)
    triangles = vertices[faces]
    if part.outline:  # a region: opaque on its face (no fan seams), a darker rim
        rim = _rim(vertices, REGION_RIM * length)
        shaded = np.vstack([_shade(triangles, np.append(0.5 + 0.5 * colour[:3], 1.0), light,
                                   eye, 'object'),
                            _shade(rim, np.append(0.7 * colour[:3], 1.0), light, eye, 'object')])
        return np.concatenate([triangles, rim]), shaded, shaded
    shaded = _shade(triangles, colour, light, eye, part.group)
    if part.group == 'cones':  # translucent sides, their edges drawn
        return triangles, shaded, np.tile(np.append(0.7 * colour[:3], 0.9), (len(faces), 1))
    return triangles, shaded, shaded  # edges in the face colour hide the seams


def _normal(corners):
    """Return the unit normal of a polygon, its corners counter-clockwise (Newell's method)."""
    normal = np.sum(np.cross(corners, np.roll(corners, -1, axis=0)), axis=0)
    return normal / max(float(np.linalg.norm(normal)), 1e-300)


def _rim(corners, width):
    """Return the triangles (2k, 3, 3) of a band ``width`` wide inside a convex polygon's edges."""
    towards = corners.mean(axis=0) - corners
    inner = corners + towards * np.minimum(
        1.0, width / np.maximum(np.linalg.norm(towards, axis=1), 1e-300))[:, None]
    after = np.roll(np.arange(len(corners)), -1)
    return np.concatenate([np.stack([corners, corners[after], inner[after]], axis=1),
                           np.stack([corners, inner[after], inner], axis=1)])


def _split_large(vertices, faces, max_edge, budget):
    """Return the mesh with triangles longer than ``max_edge`` subdivided (within a budget)."""
    import trimesh.remesh
    corners = vertices[faces]
    if np.linalg.norm(corners - np.roll(corners, 1, axis=1), axis=-1).max() <= max_edge:
        return vertices, faces
    area = 0.5 * np.linalg.norm(np.cross(corners[:, 1] - corners[:, 0],
                                         corners[:, 2] - corners[:, 0]), axis=1)
    # about area / (sqrt(3)/4 max_edge^2) pieces a triangle; a longer edge keeps the budget
    estimate = float(np.sum(np.maximum(1.0, area / (0.433 * max_edge ** 2))))
    if estimate > budget:
        max_edge *= np.sqrt(estimate / budget)
    return trimesh.remesh.subdivide_to_size(vertices, faces, max_edge, max_iter=12)


def _shade(triangles, colour, light, eye, group):
    """Return each triangle's RGBA: Lambert shading over an ambient floor (cones: flat)."""
    if group == 'cones':
        return np.repeat(colour[None, :], len(triangles), axis=0)
    normals = np.cross(triangles[:, 1] - triangles[:, 0], triangles[:, 2] - triangles[:, 0])
    normals /= np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-300)
    if group == 'object':  # faces turned away (seen through an open mesh) are darker
        floor = np.where(normals @ eye >= 0.0, 0.45, 0.25)
        factor = floor + (1.0 - floor) * np.abs(normals @ light)
    else:  # lit from the camera: a sphere's face towards it keeps the exact colour
        factor = 0.5 + 0.5 * np.clip(normals @ eye, 0.0, 1.0)
    return np.column_stack([colour[None, :3] * factor[:, None],
                            np.full(len(triangles), colour[3])])


# --- glTF (trimesh) -----------------------------------------------------------------------

def trimesh_scene(scene):
    """
    Return the scene as a ``trimesh.Scene``: group nodes, one child node per part, a camera.

    Root nodes are ``object`` and the groups of ``scene.GROUPS`` that have parts; a part's node
    has the part's name and a translation to its ``origin``.
    """
    import trimesh
    out = trimesh.Scene()
    for part in scene.parts:
        mesh = trimesh.Trimesh(part.vertices, part.faces, process=False,
                               visual=trimesh.visual.TextureVisuals(material=_material(part)))
        transform = np.eye(4)
        transform[:3, 3] = part.origin
        parent = None if part.group == 'object' else part.group
        if parent is not None and parent not in out.graph.nodes:
            out.graph.update(frame_to=parent, frame_from=out.graph.base_frame)
        out.add_geometry(mesh, node_name=part.name, geom_name=part.name,
                         parent_node_name=parent, transform=transform)
    transform, radius = camera_transform(scene)
    # near and far planes from the scene's size: a millimetre part is not clipped away
    out.camera = trimesh.scene.Camera(name='camera', resolution=(1024, 768),
                                      fov=(CAMERA_FOV * 4.0 / 3.0, CAMERA_FOV),
                                      z_near=0.01 * radius, z_far=100.0 * radius)
    out.camera_transform = transform
    return out


def _material(part):
    from trimesh.visual.material import PBRMaterial
    colour = np.round(np.asarray(part.colour) * 255).astype(np.uint8)
    translucent = part.colour[3] < 1.0
    return PBRMaterial(name=part.name, baseColorFactor=colour, metallicFactor=0.0,
                       roughnessFactor=0.85, alphaMode='BLEND' if translucent else 'OPAQUE',
                       doubleSided=translucent or part.group == 'regions')


def camera_transform(scene):
    """
    Return the 4x4 camera pose (glTF: looking along its -z, y up) of the scene's view.

    The camera lies in the view's direction from the centre of the scene's box, far enough for
    the box's bounding sphere to fit ``CAMERA_FOV``; its up is the object's z (the view's
    elevation is measured from the xy plane), or y when looking along z.

    Returns
    -------
    transform : (4, 4) float
    radius : float
        The bounding sphere's radius, mesh units.

    """
    low, high = scene.bounds()
    centre, radius = 0.5 * (low + high), 0.5 * float(np.linalg.norm(high - low))
    back = view_direction(scene.view)
    up = np.array([0.0, 0.0, 1.0]) if abs(back[2]) < 0.999 else np.array([0.0, 1.0, 0.0])
    right = np.cross(up, back)
    right /= np.linalg.norm(right)
    transform = np.eye(4)
    transform[:3, 0], transform[:3, 1], transform[:3, 2] = right, np.cross(back, right), back
    transform[:3, 3] = centre + back * radius / np.sin(np.radians(CAMERA_FOV) / 2.0) * 1.05
    return transform, radius


def glb_bytes(scene):
    """Return the GLB file of a scene (``trimesh_scene`` exported by trimesh)."""
    return trimesh_scene(scene).export(file_type='glb')


# --- HTML (trimesh's three.js page) -------------------------------------------------------

def html_page(scene):
    """
    Return one self-contained HTML page that turns the scene in a browser (drag, scroll).

    trimesh's viewer page with the title line on top, ``OFFLINE_POLICY`` (the browser refuses
    any request to elsewhere, and logs it), and a note in the console of any script error (so
    that a headless browser's log shows it).

    Raises
    ------
    FormClosureError
        ``internal_error`` if trimesh's page would load anything from elsewhere.

    """
    import trimesh.viewer.notebook
    page = trimesh.viewer.notebook.scene_to_html(trimesh_scene(scene))
    found = EXTERNAL.search(page)
    if found:
        raise FormClosureError(f'trimesh\'s viewer page loads {found.group(0)!r}: not offline; '
                               'write .glb instead', code='internal_error')
    title = html.escape(scene.title)
    banner = ('<div id="formclosure-title" style="position:absolute;top:6px;left:8px;'
              'font:13px sans-serif;background:rgba(255,255,255,0.8);padding:2px 6px;'
              f'pointer-events:none">{title}</div>')
    watch = ('<script>window.addEventListener("error", function (e) {'
             'console.error("formclosure view: script error: " + e.message);});</script>')
    page = page.replace('<head>', '<head>' + OFFLINE_POLICY + watch, 1)
    # three.js's controls keep camera.up, y by default; the object frame's up is z (the view's
    # elevation is measured from the xy plane), as in the PNG
    page = page.replace(CAMERA_LINE, CAMERA_LINE + 'camera.up.set(0,0,1);', 1)
    page = re.sub(r'<title>.*?</title>', lambda _: f'<title>{title}</title>', page, count=1)
    return page.replace('<body>', '<body>' + banner, 1)
