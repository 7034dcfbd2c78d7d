"""
The ``formclosure`` command line: the same documents as the Python API and the ROS node, offline.

    formclosure faces MESH [--scale S] [--json]   planar faces (a table, or faces_result)
    formclosure check DOC.json                    is this grasp form-closure? (check_result)
    formclosure plan REQUEST.json                 contacts on the free faces (grasp_result)
    formclosure map REQUEST.json --finger I -o MAP.png [--resolution N]
                                                  closure map of free finger I's face
    formclosure batch REQUESTS.jsonl|DIR... --out RESULTS.jsonl [--workers N] [--engine ray]
                      [--address A] [--resume] [--order input]
                                                  many requests, one JSON line per item
                                                  (``batch``; the engines in ``engines``)
    formclosure generate MESH_OR_URDF... --fingers K|NAMES [--grasps G] [--fields JSON]
                      --out GRASPS.jsonl [--views DIR] [engine and output options as batch]
                                                  grasps of whole objects, the faces chosen by
                                                  the planner, one JSON line per object
    formclosure show DOC.json -o VIEW.png|VIEW.glb|VIEW.html [--request REQUEST.json]
                      [--mesh MESH [--scale S]] [--line N] [--grasp G] [--view AZ,EL]
                                                  a result (or a request, planned first, or an
                                                  output line) drawn on its object
    formclosure gallery GRASPS.jsonl -o SHEET.png [--columns N] [--scale S]
                                                  one tile per line of an output

Documents go to stdout as JSON. Bad input prints an error document and exits with status 2; a
plan whose status is not ``ok`` exits with status 1; never a traceback. ``-`` reads standard input.
``batch`` writes its lines to ``--out`` and a summary line to stderr, and exits with 0 once
every item has its line (failed items included), 130 when interrupted (Ctrl-C, SIGINT or
SIGTERM; the finished items are kept, ``--resume`` plans the rest), 2 on bad arguments or an
unusable output file.
Each subcommand is one ``_add_<name>`` function in ``SUBCOMMANDS``; ``add_engine_options`` and
``add_output_options`` give another batch-like command the same options.
"""

import argparse
import contextlib
import json
import logging
import math
import os
import signal
import sys

from formclosure_core.documents.check import check, error_document, list_faces
from formclosure_core.documents.schemas import parse_json
from formclosure_core.errors import InvalidDocument
from formclosure_core.geometry.pieces import DEFAULT_PIECE_GAP

EXIT_OK, EXIT_NOT_FOUND, EXIT_ERROR = 0, 1, 2
EXIT_INTERRUPTED = 130  # 128 + SIGINT, as shells report it


def _read_document(path):
    try:
        text = sys.stdin.read() if path == '-' else open(path, encoding='utf-8').read()
    except OSError as exc:
        raise InvalidDocument(f'cannot read {path}: {exc.strerror}') from None
    document = parse_json(text)
    if not isinstance(document, dict):
        raise InvalidDocument('the document must be a JSON object')
    return document


def _print(document):
    json.dump(document, sys.stdout, indent=2)
    sys.stdout.write('\n')


def _faces_table(document):
    lines = [f"{document['mesh_path']}: {len(document['faces'])} planar faces, "
             f"watertight={document['watertight']}, "
             f"centre of mass={_fmt(document['center_of_mass'])}, "
             f"L={document['characteristic_length']:.6g}"]
    lines += [f'warning: {w}' for w in document['warnings']]
    lines.append(f"{'face':>4}  {'outward normal':<26}  {'area':>10}  {'centroid':<28}  "
                 f"{'convex':<6}  vertices")
    for face in document['faces']:
        lines.append(f"{face['index']:>4}  {_fmt(face['normal']):<26}  {face['area']:>10.6g}  "
                     f"{_fmt(face['centroid']):<28}  {str(face['convex']):<6}  "
                     f"{sum(len(loop) for loop in face['loops'])}")
    return '\n'.join(lines)


def _fmt(vector):
    return '(' + ', '.join(f'{x:+.4f}' for x in vector) + ')'


def _command_faces(args):
    document = list_faces(args.mesh, args.scale, piece_gap=args.piece_gap, link=args.link)
    if 'error' in document or args.json:
        _print(document)
    else:
        print(_faces_table(document))
    return EXIT_ERROR if 'error' in document else EXIT_OK


def _command_check(args):
    try:
        document = check(_read_document(args.document))
    except InvalidDocument as exc:
        document = error_document(exc)
    _print(document)
    return EXIT_ERROR if 'error' in document else EXIT_OK


def _command_plan(args):
    from formclosure_core.documents.plan import plan
    try:
        result = plan(_read_document(args.document))
    except InvalidDocument as exc:
        result = error_document(exc)
    _print(result)
    status = result.get('status', 'error')
    if status == 'error' or 'error' in result:
        return EXIT_ERROR
    return EXIT_OK if status == 'ok' else EXIT_NOT_FOUND


def _command_map(args):
    from formclosure_core.documents import closure_map
    from formclosure_core.errors import FormClosureError
    try:
        cmap = closure_map.closure_map(_read_document(args.document), finger=args.finger,
                                       resolution=args.resolution)
        closure_map.render(cmap, args.out)
    except FormClosureError as exc:
        _print(error_document(exc))
        return EXIT_ERROR
    print(f'{args.out}: free finger {args.finger} on face {cmap.face.index}, '
          f'{int(cmap.closure.sum())} of {int(cmap.inside.sum())} grid points form-closure, '
          f'answer {cmap.status}', file=sys.stderr)
    return EXIT_OK


def _command_show(args):
    from formclosure_core.documents import answers, views
    from formclosure_core.errors import FormClosureError
    try:
        views.view_format(args.out)  # before any planning
        request = answers.read_document(args.request) if args.request else None
        answer = answers.load_answer(answers.read_document(args.document, args.line),
                                     request=request, mesh=args.mesh, scale=args.scale)
        scene = views.write_answer_view(answer.result, answer.obj, args.out, name=answer.name,
                                        grasp=args.grasp, view=args.view, hand=answer.hand)
    except FormClosureError as exc:
        _print(error_document(exc))
        return EXIT_ERROR
    contacts = scene.group('contacts')
    free = sum(part.name.endswith('(free)') for part in contacts)
    print(f'{args.out}: {scene.title}; {len(contacts) - free} fixed and {free} free contact(s), '
          f'view {scene.view[0]:g},{scene.view[1]:g}', file=sys.stderr)
    return EXIT_OK


def _command_gallery(args):
    from formclosure_core.documents import gallery, views
    from formclosure_core.errors import FormClosureError, InvalidParameter
    try:
        if views.view_format(args.out) != 'png':
            raise InvalidParameter(f'{args.out}: a gallery is a PNG picture (.png)')
        views.pyplot()  # the plot extra, before any object is loaded
        tiles = gallery.gallery_tiles(args.grasps, scale=args.scale)
        gallery.render_gallery(tiles, args.out, columns=args.columns)
    except FormClosureError as exc:
        _print(error_document(exc))
        return EXIT_ERROR
    errors = sum(tile.scene is None for tile in tiles)
    print(f'{args.out}: {len(tiles)} tiles, {len(tiles) - errors} drawn, {errors} error(s)',
          file=sys.stderr)
    return EXIT_OK


def _batch_workers():
    """Return the default ``--workers``: the cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on every platform
        return os.cpu_count() or 1


def _raise_keyboard_interrupt(signum, frame):
    raise KeyboardInterrupt


@contextlib.contextmanager
def _interrupts_stop_the_batch():
    """
    Make SIGINT and SIGTERM raise ``KeyboardInterrupt`` (the batch's clean stop) meanwhile.

    Set explicitly because a process started in the background by a script inherits SIGINT
    ignored, and ``ray.init`` replaces the SIGTERM handler with an exit; so it is entered after
    the engine. The previous handlers come back on exit.
    """
    previous = {sig: signal.signal(sig, handler) for sig, handler in (
        (signal.SIGINT, signal.default_int_handler), (signal.SIGTERM, _raise_keyboard_interrupt))}
    try:
        yield
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


def _open_batch(args, make_items):
    """
    Return the batch's (engine, items, output), checked before anything runs.

    Raises
    ------
    InvalidDocument
        An input that does not exist, an unusable ``--out``, ``--address`` without Ray, bad
        ``--fields``.

    """
    from formclosure_core.documents import batch
    from formclosure_core.documents.engines import make_engine
    try:
        engine = make_engine(args.engine, args.workers, args.address)
    except ValueError as exc:
        raise InvalidDocument(str(exc)) from None
    items = make_items()
    try:
        output = batch.Output(args.out, resume=args.resume, overwrite=args.overwrite)
    except OSError as exc:
        raise InvalidDocument(f'cannot open {args.out}: {exc.strerror}') from None
    return engine, items, output


def _run_lines(args, make_items, task):
    """Run ``task`` on every item into ``--out`` (``batch.run_batch``); return the exit status."""
    from formclosure_core.documents import batch
    try:
        engine, items, output = _open_batch(args, make_items)
    except InvalidDocument as exc:
        _print(error_document(exc))
        return EXIT_ERROR
    try:
        with engine, _interrupts_stop_the_batch():
            summary = batch.run_batch(items, output, engine, task=task, progress=args.progress)
    except ImportError as exc:  # --engine ray without the extra
        _print(error_document(InvalidDocument(str(exc))))
        return EXIT_ERROR
    finally:
        output.close()
    if args.order == 'input' and not summary.interrupted:
        batch.sort_output(args.out)
    print(summary.line(), file=sys.stderr)
    return EXIT_INTERRUPTED if summary.interrupted else EXIT_OK


def _command_batch(args):
    from formclosure_core.documents import batch
    return _run_lines(args, lambda: batch.read_items(args.inputs, exclude=[args.out]),
                      batch.plan_item)


def _command_generate(args):
    from formclosure_core.documents import generate

    def items():
        fields = parse_json(args.fields) if args.fields else {}
        return generate.object_items(args.objects, args.fingers, args.grasps, fields,
                                     views=_views_folder(args.views))
    return _run_lines(args, items, generate.generate_item)


def _views_folder(folder):
    """
    Return ``--views`` as an absolute folder, made if missing (None when not given).

    Raises
    ------
    InvalidDocument
        When the folder cannot be made, or matplotlib (the plot extra) is missing.

    """
    if folder is None:
        return None
    from formclosure_core.documents import views
    from formclosure_core.errors import FormClosureError
    try:
        views.pyplot()
    except FormClosureError as exc:
        raise InvalidDocument(f'--views: {exc.message}') from None
    try:
        os.makedirs(folder, exist_ok=True)
    except OSError as exc:
        raise InvalidDocument(f'--views {folder}: {exc.strerror}') from None
    return os.path.abspath(folder)


def _add_faces(sub):
    parser = sub.add_parser('faces', help='list the planar faces of a mesh or URDF object')
    parser.add_argument('mesh', help='mesh file (STL, OBJ, PLY, OFF, GLB) or URDF file')
    parser.add_argument('--scale', type=float, default=1.0, help='mesh_scale (default 1)')
    parser.add_argument('--piece-gap', type=float, default=DEFAULT_PIECE_GAP,
                        help='piece_gap: slits narrower than this fraction of the '
                        f'bounding-box diagonal are closed (default {DEFAULT_PIECE_GAP:g})')
    parser.add_argument('--link', help="URDF files: the object's link")
    parser.add_argument('--json', action='store_true', help='print the faces_result document')
    parser.set_defaults(run=_command_faces)


def _add_check(sub):
    parser = sub.add_parser('check', help='decide form-closure of a given grasp')
    parser.add_argument('document', help='check request (JSON file, or - for stdin)')
    parser.set_defaults(run=_command_check)


def _add_plan(sub):
    parser = sub.add_parser('plan', help='plan contacts on the free faces')
    parser.add_argument('document', help='grasp request (JSON file, or - for stdin)')
    parser.set_defaults(run=_command_plan)


def _add_map(sub):
    parser = sub.add_parser('map', help="draw a free finger's closure map (the plot extra)")
    parser.add_argument('document', help='grasp request (JSON file, or - for stdin)')
    parser.add_argument('--finger', type=int, default=0,
                        help='free finger index, 0 = the first free_faces entry (default 0)')
    parser.add_argument('-o', '--out', required=True, help='image file (PNG, SVG, PDF ...)')
    parser.add_argument('--resolution', type=_positive_int, default=120,
                        help='grid points along the longer side of the face (default 120; '
                        'one reference LP each)')
    parser.set_defaults(run=_command_map)


def add_engine_options(parser):
    """Add the engine options (``--workers``, ``--engine``, ``--address``) to a parser."""
    parser.add_argument('--workers', type=_positive_int, default=_batch_workers(),
                        help='worker processes (default: the number of cores); with --engine '
                        "ray, the local Ray's CPUs")
    parser.add_argument('--engine', choices=('process', 'ray'), default='process',
                        help='process: a local process pool (default); ray: Ray tasks (the '
                        'extra [ray])')
    parser.add_argument('--address', help='--engine ray: the address of a running Ray cluster '
                        '(default: a local Ray, started and stopped here)')


def add_output_options(parser):
    """Add the JSON-lines output options (``--out``, ``--resume``, ...) to a parser."""
    parser.add_argument('--out', required=True, help='JSON-lines output, one line per item, '
                        'appended as each finishes')
    parser.add_argument('--resume', action='store_true',
                        help='keep the lines in --out and skip their items')
    parser.add_argument('--overwrite', action='store_true', help='start --out again')
    parser.add_argument('--order', choices=('completion', 'input'), default='completion',
                        help='completion: lines as items finish (default); input: sorted into '
                        'input order once the batch is complete')
    parser.add_argument('--progress', action=argparse.BooleanOptionalAction, default=None,
                        help='progress bar on stderr (default: when stderr is a terminal)')


def _add_batch(sub):
    parser = sub.add_parser('batch', help='plan many grasp requests into a JSON-lines file')
    parser.add_argument('inputs', nargs='+', metavar='REQUESTS.jsonl|DIR',
                        help='JSON-lines files of requests, folders of *.json / *.jsonl files')
    add_output_options(parser)
    add_engine_options(parser)
    parser.set_defaults(run=_command_batch)


def _add_generate(sub):
    parser = sub.add_parser('generate', help='plan grasps of whole objects (the planner '
                            'chooses the faces) into a JSON-lines file')
    parser.add_argument('objects', nargs='+', metavar='MESH_OR_URDF',
                        help='mesh files (STL, OBJ, PLY, OFF, GLB) or URDF files, one object each')
    parser.add_argument('--fingers', type=_fingers, required=True,
                        help='free fingers k per grasp (1 to 4; with no fixed contacts at least '
                        '3), or with a hand in --fields the names of the free fingers, comma '
                        'separated (e.g. thumb,index)')
    parser.add_argument('--grasps', type=_positive_int, default=1,
                        help='grasps G per object, on distinct face tuples (default 1)')
    parser.add_argument('--fields', metavar='JSON',
                        help='further grasp_request fields for every object, a JSON object, e.g. '
                        '\'{"friction_coefficient": 0.8, "work_budget": 1000}\' (items are bounded '
                        'by work_budget: by default 250 units per second of time_budget_s)')
    parser.add_argument('--views', metavar='DIR',
                        help="draw each object's best grasp into DIR/<object>.png, as "
                        'formclosure show does (the plot extra)')
    add_output_options(parser)
    add_engine_options(parser)
    parser.set_defaults(run=_command_generate)


def _add_show(sub):
    parser = sub.add_parser('show', help='draw a grasp on its object: PNG, glTF (.glb) or an '
                            'HTML page')
    parser.add_argument('document', help='grasp result, grasp request (planned first) or a '
                        'line of a batch or generate output (JSON file, or - for stdin)')
    parser.add_argument('-o', '--out', required=True,
                        help='VIEW.png (the plot extra), VIEW.glb or VIEW.html')
    parser.add_argument('--request', metavar='REQUEST.json',
                        help='the request a result answers (its object)')
    parser.add_argument('--mesh', help="the result's object: mesh or URDF file")
    parser.add_argument('--scale', type=float,
                        help='mesh_scale of --mesh, or of the object of a generate line '
                        '(default 1)')
    parser.add_argument('--line', type=_positive_int,
                        help='the N-th line of a JSON-lines output (from 1)')
    parser.add_argument('--grasp', type=_non_negative_int, default=0,
                        help='which of the result\'s grasps (default 0: the best)')
    parser.add_argument('--view', type=_view_angles, metavar='AZ,EL',
                        help='azimuth,elevation in degrees, z up (default: the view the '
                        'fewest contacts face away from)')
    parser.set_defaults(run=_command_show)


def _add_gallery(sub):
    parser = sub.add_parser('gallery', help='a contact sheet of a batch or generate output, '
                            'one tile per line (the plot extra)')
    parser.add_argument('grasps', metavar='GRASPS.jsonl', help='batch or generate output')
    parser.add_argument('-o', '--out', required=True, help='SHEET.png')
    parser.add_argument('--columns', type=_positive_int, help='tiles per row (default 5)')
    parser.add_argument('--scale', type=float,
                        help="mesh_scale of a generate output's objects (default 1)")
    parser.set_defaults(run=_command_gallery)


def _positive_int(text):
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f'must be >= 1, got {value}')
    return value


def _fingers(text):
    """Return ``--fingers``: a count k, or the free fingers' names (a hand's, comma separated)."""
    if text.strip().isdigit():
        return _positive_int(text)
    names = [name.strip() for name in text.split(',')]
    if not all(names):
        raise argparse.ArgumentTypeError(f'a count or comma-separated finger names, got {text!r}')
    return names


def _non_negative_int(text):
    value = int(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f'must be >= 0, got {value}')
    return value


def _view_angles(text):
    """Return ``'AZ,EL'`` as two finite floats (degrees)."""
    try:
        azimuth, elevation = (float(word) for word in text.split(','))
    except ValueError:
        raise argparse.ArgumentTypeError(f'azimuth,elevation in degrees, got {text!r}') from None
    if not all(map(math.isfinite, (azimuth, elevation))):
        raise argparse.ArgumentTypeError(f'finite angles, got {text!r}')
    return azimuth, elevation


# One function per subcommand adds its parser (and sets ``run``); a new subcommand is one more.
SUBCOMMANDS = (_add_faces, _add_check, _add_plan, _add_map, _add_batch, _add_generate,
               _add_show, _add_gallery)


def build_parser():
    """Return the argument parser of ``formclosure``."""
    parser = argparse.ArgumentParser(prog='formclosure', description=__doc__.split('\n')[1])
    parser.add_argument('-v', '--verbose', action='store_true', help='log details to stderr')
    sub = parser.add_subparsers(dest='command', required=True)
    for add in SUBCOMMANDS:
        add(sub)
    return parser


def main(argv=None):
    """Run the command line; return the exit status."""
    args = build_parser().parse_args(argv)
    logging.basicConfig(level=logging.DEBUG if args.verbose else logging.WARNING,
                        format='%(levelname)s %(name)s: %(message)s', stream=sys.stderr)
    try:
        return args.run(args)
    except KeyboardInterrupt:  # outside a batch's own handling (e.g. while reading its input)
        return EXIT_INTERRUPTED
    except BrokenPipeError:  # the reader went away (``formclosure plan R.json | head``)
        # Python's own advice: point stdout at devnull, so that the flush at exit cannot raise
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 128 + signal.SIGPIPE  # as a shell reports a pipeline member ended by SIGPIPE
    except Exception as exc:  # noqa: BLE001 - an error document, never a traceback
        logging.getLogger(__name__).debug('internal error', exc_info=True)
        _print(error_document(exc))
        return EXIT_ERROR


if __name__ == '__main__':
    sys.exit(main())
