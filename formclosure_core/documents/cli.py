"""
The ``formclosure`` command line: the same documents as the Python API and the ROS node, offline.

    formclosure faces MESH [--scale S] [--json]   planar faces (a table, or faces_result)
    formclosure check DOC.json                    is this grasp form-closure? (check_result)
    formclosure plan REQUEST.json                 contacts on the free faces (grasp_result)

Documents go to stdout as JSON. Bad input prints an error document and exits with status 2; a
plan whose status is not ``ok`` exits with status 1; never a traceback. ``-`` reads standard input.
"""

import argparse
import json
import logging
import sys

from formclosure_core.documents.check import check, error_document, list_faces
from formclosure_core.documents.schemas import parse_json
from formclosure_core.errors import InvalidDocument
from formclosure_core.geometry.pieces import DEFAULT_PIECE_GAP

EXIT_OK, EXIT_NOT_FOUND, EXIT_ERROR = 0, 1, 2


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


def build_parser():
    """Return the argument parser of ``formclosure``."""
    parser = argparse.ArgumentParser(prog='formclosure', description=__doc__.split('\n')[1])
    parser.add_argument('-v', '--verbose', action='store_true', help='log details to stderr')
    sub = parser.add_subparsers(dest='command', required=True)
    faces_parser = sub.add_parser('faces', help='list the planar faces of a mesh or URDF object')
    faces_parser.add_argument('mesh', help='mesh file (STL, OBJ, PLY, OFF, GLB) or URDF file')
    faces_parser.add_argument('--scale', type=float, default=1.0, help='mesh_scale (default 1)')
    faces_parser.add_argument('--piece-gap', type=float, default=DEFAULT_PIECE_GAP,
                              help='piece_gap: slits narrower than this fraction of the '
                              f'bounding-box diagonal are closed (default {DEFAULT_PIECE_GAP:g})')
    faces_parser.add_argument('--link', help="URDF files: the object's link")
    faces_parser.add_argument('--json', action='store_true',
                              help='print the faces_result document')
    faces_parser.set_defaults(run=_command_faces)
    check_parser = sub.add_parser('check', help='decide form-closure of a given grasp')
    check_parser.add_argument('document', help='check request (JSON file, or - for stdin)')
    check_parser.set_defaults(run=_command_check)
    plan_parser = sub.add_parser('plan', help='plan contacts on the free faces')
    plan_parser.add_argument('document', help='grasp request (JSON file, or - for stdin)')
    plan_parser.set_defaults(run=_command_plan)
    return parser


def main(argv=None):
    """Run the command line; return the exit status."""
    args = build_parser().parse_args(argv)
    logging.basicConfig(level=logging.DEBUG if args.verbose else logging.WARNING,
                        format='%(levelname)s %(name)s: %(message)s', stream=sys.stderr)
    try:
        return args.run(args)
    except Exception as exc:  # noqa: BLE001 - an error document, never a traceback
        logging.getLogger(__name__).debug('internal error', exc_info=True)
        _print(error_document(exc))
        return EXIT_ERROR


if __name__ == '__main__':
    sys.exit(main())
