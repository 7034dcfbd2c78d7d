"""
Closure maps: where on its face one free finger may go, with the other contacts held.

``closure_map`` plans a grasp request, then sweeps free finger I over a grid of its face in the
face's (lambda1, lambda2) frame (mesh units) with every other contact where the answer puts it,
and records at each grid point inside the face the reference LP's verdict (``closure.lp``) and the
index u the request minimizes (the centroid one for ``robust``). ``render`` draws what the paper's
Figs. 4 to 8 show, for any request: the face, the closure region (filled grid cells), level lines
of u, the u-optimal start, the answer and its certified contact region. matplotlib is an optional
extra (``pip install .[plot]``): only ``render`` needs it.
"""

from dataclasses import dataclass, replace
from typing import Optional, Tuple

import numpy as np

from formclosure_core.documents.plan import merged_request
from formclosure_core.documents.request_problem import load_request_object, problem_from_request
from formclosure_core.errors import FormClosureError, InvalidParameter
from formclosure_core.synthesis.context import objective_reference, prepare
from formclosure_core.synthesis.solve import solve
from formclosure_core.tolerances import DEFAULT_TOLERANCES

DEFAULT_RESOLUTION = 120  # grid points along the longer side of the face's bounding box


class PlotUnavailable(FormClosureError):
    """matplotlib is not installed (the ``plot`` extra)."""

    code = 'internal_error'


@dataclass(frozen=True)
class ClosureMap:
    """
    One free finger's closure map.

    Attributes
    ----------
    finger : int
        Free finger index (0 = the first entry of ``free_faces``).
    face : PlanarFace
    lambda1, lambda2 : (a,), (b,) float
        Grid coordinates, mesh units.
    closure : (b, a) bool
        Reference-LP form-closure with the finger at the grid point (False outside the face).
    inside : (b, a) bool
        The grid point lies on the face.
    u : (b, a) float
        The request's index u at the grid point, mesh units squared.
    start : (2,) float
        The u-optimal start of the finger (the paper's Algorithm 2 step 1).
    answer : (2,) float or None
        The answer's position of the finger (None unless the status is ok).
    region : (q, 2) float or None
        Its certified contact region.
    status : str
        The plan's status.
    title : str

    """

    finger: int
    face: object
    lambda1: np.ndarray
    lambda2: np.ndarray
    closure: np.ndarray
    inside: np.ndarray
    u: np.ndarray
    start: np.ndarray
    answer: Optional[np.ndarray]
    region: Optional[np.ndarray]
    status: str
    title: str


def closure_map(document, finger=0, resolution=DEFAULT_RESOLUTION, mesh_loader=None,
                tol=DEFAULT_TOLERANCES):
    """
    Return the closure map of free finger ``finger`` of a ``grasp_request`` document.

    The other free fingers stay where the answer puts them, so with several free fingers the
    request must be answered ``ok``; with one, any status maps (the fixed contacts alone).

    Raises
    ------
    FormClosureError
        Whatever ``plan`` would answer with an error document; ``InvalidParameter`` for a
        finger index out of range or a resolution below 2.

    """
    request = merged_request(document)
    problem = problem_from_request(request, load_request_object(request, mesh_loader, tol, {}),
                                   tol)
    if not 0 <= finger < problem.n_free:
        raise InvalidParameter(f'--finger {finger}: the request has {problem.n_free} free '
                               f'finger(s), 0..{problem.n_free - 1}')
    if resolution < 2:
        raise InvalidParameter(f'resolution must be at least 2, got {resolution}')
    result = solve(problem, tol)
    ok = result.status.value == 'ok'
    if not ok and problem.n_free > 1:
        raise InvalidParameter(f'the request is answered {result.status.value}: with several '
                               'free fingers the map needs an answer to place the others')
    searched = replace(problem, objective='centroid') if problem.objective == 'robust' else problem
    ctx = prepare(searched, tol)
    base = np.concatenate([c.lam for c in result.contacts[len(problem.fixed_contacts):]]) \
        if ok else ctx.start.copy()
    face = problem.free_faces[finger]
    lambda1, lambda2, points = _grid(face, resolution)
    inside = face.contains(points)
    lam = np.repeat(base[None, :], len(points), axis=0)
    lam[:, 2 * finger:2 * finger + 2] = points
    closure = np.zeros(len(points), dtype=bool)
    for i in np.flatnonzero(inside):
        closure[i] = ctx.reference(lam[i]).form_closure
    u = np.array([objective_reference(searched, ctx.fingers, row) for row in lam])
    shape = (len(lambda2), len(lambda1))
    region = result.regions.contacts[len(problem.fixed_contacts) + finger].lam if ok else None
    return ClosureMap(finger, face, lambda1, lambda2, closure.reshape(shape),
                      inside.reshape(shape), u.reshape(shape),
                      ctx.start[2 * finger:2 * finger + 2].copy(),
                      base[2 * finger:2 * finger + 2].copy() if ok else None, region,
                      result.status.value, _title(problem, finger, face))


def _grid(face, resolution):
    """Return the grid axes and points (a*b, 2) over the face's bounding box."""
    outer = np.asarray(face.loops_2d[0], dtype=float)
    low, high = outer.min(axis=0), outer.max(axis=0)
    step = float(np.max(high - low)) / (resolution - 1)
    lambda1 = np.arange(low[0], high[0] + 0.5 * step, step)
    lambda2 = np.arange(low[1], high[1] + 0.5 * step, step)
    g1, g2 = np.meshgrid(lambda1, lambda2)
    return lambda1, lambda2, np.column_stack([g1.ravel(), g2.ravel()])


def _title(problem, finger, face):
    return (f'{problem.request_id or "request"}: free finger {finger} on face {face.index}, '
            f'mu {problem.mu:g}, {problem.m} edges, objective {problem.objective}')


def render(cmap, path, dpi=120):
    """
    Draw a ``ClosureMap`` into an image file (PNG, or any format matplotlib knows by suffix).

    Raises
    ------
    PlotUnavailable
        When matplotlib is not installed.

    """
    plt = _pyplot()
    figure, axes = plt.subplots(figsize=(6.4, 5.6), dpi=dpi)
    try:
        _draw(axes, cmap)
        figure.tight_layout()
        figure.savefig(path)
    finally:
        plt.close(figure)


def _pyplot():
    try:
        import matplotlib
    except ImportError:
        raise PlotUnavailable("formclosure map needs matplotlib: install the plot extra "
                              "(pip install '.[plot]' in the project, or pip install "
                              'matplotlib)') from None
    matplotlib.use('Agg')  # files only, no screen: the same on a robot and in CI
    import matplotlib.pyplot as plt
    return plt


def _draw(axes, cmap):
    from matplotlib.colors import ListedColormap
    extent = _cell_extent(cmap.lambda1, cmap.lambda2)
    shade = np.where(cmap.inside, np.where(cmap.closure, 2.0, 1.0), 0.0)
    axes.imshow(shade, origin='lower', extent=extent, interpolation='nearest', vmin=0, vmax=2,
                cmap=ListedColormap(['white', '#e6e6e6', '#9fd49f']), aspect='equal')
    for loop in cmap.face.loops_2d:
        closed = np.vstack([loop, loop[:1]])
        axes.plot(closed[:, 0], closed[:, 1], color='black', linewidth=1.2)
    masked = np.ma.masked_where(~cmap.inside, cmap.u)
    levels = axes.contour(cmap.lambda1, cmap.lambda2, masked, levels=10, colors='#4060a0',
                          linewidths=0.7)
    axes.clabel(levels, fontsize=6, fmt='%.3g')
    axes.plot(*cmap.start, marker='x', color='#c03030', markersize=9, linestyle='none',
              label='u-optimal start')
    if cmap.region is not None and len(cmap.region) >= 3:
        closed = np.vstack([cmap.region, cmap.region[:1]])
        axes.fill(closed[:, 0], closed[:, 1], color='#f08020', alpha=0.35,
                  label='certified region')
    if cmap.answer is not None:
        axes.plot(*cmap.answer, marker='o', color='#f08020', markeredgecolor='black',
                  linestyle='none', label='answer')
    axes.plot([], [], color='#9fd49f', linewidth=8, label='form-closure (reference LP)')
    axes.set_xlabel('lambda1 (mesh units)')
    axes.set_ylabel('lambda2 (mesh units)')
    axes.set_title(cmap.title + f' [{cmap.status}]', fontsize=8)
    axes.legend(loc='upper right', fontsize=7, framealpha=0.85)


def _cell_extent(lambda1, lambda2) -> Tuple[float, float, float, float]:
    """Return imshow's extent so that each grid point is the centre of its cell."""
    h1 = 0.5 * (lambda1[1] - lambda1[0]) if len(lambda1) > 1 else 0.5
    h2 = 0.5 * (lambda2[1] - lambda2[0]) if len(lambda2) > 1 else 0.5
    return (lambda1[0] - h1, lambda1[-1] + h1, lambda2[0] - h2, lambda2[-1] + h2)
