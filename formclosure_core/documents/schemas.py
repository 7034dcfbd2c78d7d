"""
The JSON Schemas of every document, loaded from ``msg_schemas/`` and used with jsonschema.

``validate`` first runs fastjsonschema's compiled validator (about 17x as fast on a request,
measured: 0.15 ms against 2.6 ms), and only when that refuses the document jsonschema's, which
then words the error: the errors are jsonschema's, and a document fastjsonschema accepted is one
jsonschema accepts too (the schemas use only keywords both read alike, ``SHARED_KEYWORDS``;
``test_schemas`` checks the verdicts agree on mutated documents).

The schemas are the one source for the CLI, the Python API and the ROS node. They are found in
every install mode: a source checkout or ``pip install -e`` (``msg_schemas/`` beside the
packages), a ``pip install .`` (``<prefix>/share/formclosure_ros/msg_schemas``), and a colcon
install (the same ``share`` folder of the package's ament prefix).
"""

import copy
import functools
import json
import math
import os
from pathlib import Path
import sys

import fastjsonschema
import jsonschema

from formclosure_core.errors import InvalidDocument
from formclosure_core.limits import FIELD_RANGES

PACKAGE = 'formclosure_ros'
# The keywords the schemas may use: draft 2020-12 and draft-07 (fastjsonschema's newest) read them
# alike. ``load_schema`` refuses a schema with another.
SHARED_KEYWORDS = frozenset({
    '$schema', '$id', '$ref', '$defs', 'title', 'description', 'default', 'type', 'enum',
    'const', 'properties', 'required', 'additionalProperties', 'items', 'minItems', 'maxItems',
    'minimum', 'maximum', 'exclusiveMinimum', 'exclusiveMaximum', 'minLength', 'maxLength',
    'allOf', 'anyOf', 'oneOf', 'not', 'if', 'then', 'else'})
_DRAFT7 = 'http://json-schema.org/draft-07/schema#'


def schema_dir():
    """
    Return the folder holding the JSON Schemas.

    Raises
    ------
    FileNotFoundError
        When no candidate folder has the schemas (a broken install).

    """
    core = Path(__file__).resolve().parents[1]  # the formclosure_core package folder
    candidates = [core.parent / 'msg_schemas']
    if len(core.parents) > 3:  # colcon / pip: <prefix>/lib/pythonX.Y/site-packages/<pkg>/
        candidates.append(core.parents[3] / 'share' / PACKAGE / 'msg_schemas')
    candidates.append(Path(sys.prefix) / 'share' / PACKAGE / 'msg_schemas')
    for prefix in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep):
        if prefix:
            candidates.append(Path(prefix) / 'share' / PACKAGE / 'msg_schemas')
    for folder in candidates:
        if (folder / 'error.schema.json').is_file():
            return folder
    raise FileNotFoundError('formclosure JSON Schemas not found; looked in: '
                            + ', '.join(str(c) for c in candidates))


@functools.lru_cache(maxsize=None)
def load_schema(name):
    """Return the schema ``msg_schemas/<name>.schema.json`` as a dict (cached)."""
    with open(schema_dir() / f'{name}.schema.json', encoding='utf-8') as handle:
        schema = json.load(handle)
    jsonschema.Draft202012Validator.check_schema(schema)
    check_field_ranges(schema, name)
    check_keywords(schema, name)
    return schema


def check_keywords(schema, name, where='#'):
    """
    Check that a schema uses only ``SHARED_KEYWORDS`` (property names aside).

    Raises
    ------
    ValueError
        Naming the first other keyword and where it stands.

    """
    if isinstance(schema, list):
        for k, item in enumerate(schema):
            check_keywords(item, name, f'{where}/{k}')
        return
    if not isinstance(schema, dict):
        return
    for key, value in schema.items():
        if key not in SHARED_KEYWORDS:
            raise ValueError(f'{name}.schema.json: keyword {key!r} at {where} is not one that '
                             'fastjsonschema and jsonschema read alike')
        if key in ('properties', '$defs'):
            for child, sub in value.items():
                check_keywords(sub, name, f'{where}/{key}/{child}')
        elif isinstance(value, (dict, list)) and key not in ('enum', 'const', 'default'):
            check_keywords(value, name, f'{where}/{key}')


RANGE_KEYWORDS = ('minimum', 'exclusiveMinimum', 'maximum', 'exclusiveMaximum')


def check_field_ranges(schema, name):
    """
    Check that a schema states every range of ``limits.FIELD_RANGES`` as the table has it.

    A property named in the table (and, in a request schema, the items of ``$defs/vector3`` as
    ``coordinate``) either carries the range as keywords (``minimum``,
    ``maximum``: the validator enforces them) or, where the planner enforces it (answering
    ``invalid_parameter``), names the range's formula (``Range.text``) in its description.

    Raises
    ------
    ValueError
        When a schema file and the table disagree (a broken edit, not a bad request).

    """
    named = list(schema.get('properties', {}).items())
    vector = schema.get('$defs', {}).get('vector3')
    if vector is not None and 'request' in name:  # the coordinates a caller sends
        named.append(('coordinate', vector['items']))
    for field, properties in named:
        limits = FIELD_RANGES.get(field)
        if limits is None:
            continue
        keywords = {k: properties[k] for k in RANGE_KEYWORDS if k in properties}
        if keywords:
            if keywords != limits.schema_keywords():
                raise ValueError(f'{name}.schema.json: {field} states {keywords}, the table '
                                 f'{limits.schema_keywords()}')
        elif limits.text(field) not in properties.get('description', ''):
            raise ValueError(f'{name}.schema.json: {field} must state {limits.text(field)!r}')


@functools.lru_cache(maxsize=None)
def _validator(name):
    return jsonschema.Draft202012Validator(load_schema(name))


@functools.lru_cache(maxsize=None)
def _fast_validator(name):
    """Return fastjsonschema's compiled validator of schema ``name`` (read as draft-07)."""
    schema = copy.deepcopy(load_schema(name))
    schema.pop('$id', None)  # a relative id, which fastjsonschema would try to fetch refs from
    schema['$schema'] = _DRAFT7
    # use_default=False: by default fastjsonschema writes the schemas' defaults into the
    # document it checks; the planner must see the document as sent
    return fastjsonschema.compile(schema, use_default=False)


def fast_accepts(document, name):
    """Return whether fastjsonschema's validator accepts ``document`` (``validate``'s screen)."""
    try:
        _fast_validator(name)(document)
    except (fastjsonschema.JsonSchemaException, TypeError, ValueError, RecursionError):
        return False  # jsonschema judges and words the error
    return True


def validate(document, name):
    """
    Validate ``document`` against schema ``name``.

    Raises
    ------
    InvalidDocument
        With the first violation's path and message (jsonschema's).

    """
    if fast_accepts(document, name):
        return
    errors = sorted(_validator(name).iter_errors(document), key=lambda e: list(e.path))
    if errors:
        first = errors[0]
        where = '/'.join(str(p) for p in first.absolute_path) or '(document)'
        raise InvalidDocument(f'{name}: at {where}: {first.message}')


def non_finite_path(document, where='(document)'):
    """
    Return the path of the first non-finite number in a JSON-like document, or None.

    ``json.dumps(..., allow_nan=False)`` refuses such a document; the planner never answers one
    (``plan.plan`` turns it into ``internal_error``). That refusal, in C, tells first whether
    there is any (a third of the walk's time on an answer with regions); only then is the
    document walked for the path.
    """
    try:
        json.dumps(document, allow_nan=False)
        return None
    except (ValueError, TypeError):  # a non-finite number, or a value JSON has no form for
        return _non_finite_walk(document, where)


def _non_finite_walk(document, where):
    """Return ``non_finite_path`` by walking the document (depth first, in key order)."""
    if isinstance(document, float):
        return None if math.isfinite(document) else where
    if isinstance(document, dict):
        items = document.items()
    elif isinstance(document, (list, tuple)):
        items = enumerate(document)
    else:
        return None
    for key, value in items:
        found = _non_finite_walk(value, f'{where}/{key}')
        if found is not None:
            return found
    return None


def parse_json(text):
    """
    Parse a JSON text; reject NaN and Infinity (not JSON) with ``InvalidDocument``.

    Parameters
    ----------
    text : str or bytes

    """
    def _reject(constant):
        raise InvalidDocument(f'not JSON: {constant} is not allowed')
    def _finite_float(literal):
        value = float(literal)
        if not math.isfinite(value):
            raise InvalidDocument(f'not JSON for formclosure: {literal} overflows a double')
        return value
    try:
        return json.loads(text, parse_constant=_reject, parse_float=_finite_float)
    except json.JSONDecodeError as exc:
        raise InvalidDocument(f'not JSON: {exc}') from None
    except RecursionError:
        raise InvalidDocument('not JSON: nested too deeply') from None
    except UnicodeDecodeError as exc:
        raise InvalidDocument(f'not JSON: not UTF-8 text ({exc.reason})') from None
