"""
Batches of grasp requests: items in, one JSON line per item out (``formclosure batch``).

Input: JSON-lines files (one ``grasp_request`` document per line; blank lines are skipped) and
folders (every ``*.json`` file below one, a document each, and every ``*.jsonl`` file, in path
order). Each request is an ``Item``:

- ``source``: where it came from, ``FILE:LINE`` (1-based) for a line, ``FILE`` for a document
  file, paths as given on the command line (normalized);
- ``key``: its ``request_id`` when that is a non-empty string no other item of the input has,
  else its ``source``. So ``--resume`` is exact for any input: by id where ids are unique, by
  position where they repeat or are missing (resume then needs the same input files, named the
  same way, unchanged above that line);
- ``index``: its position in the input (0-based), the sort key for input order.

A line that is not JSON, or a file that cannot be read, is an item too: its result is an
``invalid_request`` error result. Relative ``mesh_path`` values are taken against the current
folder (as by ``formclosure plan``) and made absolute before the items are handed out, so every
worker, local or on a cluster, reads the same file.

Output: one line per item, appended as each item finishes (completion order, not input order;
``--order input`` sorts the file once the batch is complete, or sort by ``index``), each a JSON
object::

    {"key": ..., "index": ..., "source": ..., "result": <a complete grasp_result document>}

where an item whose worker process died gets the error result ``worker_died``, and one whose
task raised gets ``internal_error`` naming the exception. Every line is written with one ``write`` to a file
opened for appending, so a killed run leaves whole lines (a torn last line, possible only when a
write is cut short, e.g. the disk is full, is removed by ``--resume``). ``--resume`` skips the
items whose key is already in the output.

The task function on one item is ``plan_item``; ``run_batch`` takes any such task, so a command
that plans other items (objects, with automatic face choice) reuses the engines, the output file,
``--resume`` and the progress bar.
"""

import collections
import dataclasses
from dataclasses import dataclass, field
import json
import logging
import os
from pathlib import Path
import time

from formclosure_core.documents.engines import Failure
from formclosure_core.documents.plan import BUILTIN_DEFAULTS, error_result, plan
from formclosure_core.documents.schemas import parse_json
from formclosure_core.errors import FormClosureError, InvalidDocument
from formclosure_core.limits import FIELD_RANGES

LOGGER = logging.getLogger(__name__)

DOCUMENT_SUFFIX, LINES_SUFFIX = '.json', '.jsonl'
# The work budget of an item that sets none, per second of its ``time_budget_s`` (``budget``:
# units of deterministic work, about one LP each), so that a dataset does not depend on how busy
# the machines were. A quiet 2-core machine here does about 450-550 units a CPU second on the
# examples' searches that run to the clock (measured with the time budget alone; see the README):
# half of that leaves the clock, the safety net, twice the time the work needs. ``"work_budget":
# null`` in a request (or in ``generate --fields``) turns it off.
WORK_UNITS_PER_SECOND = 250


@dataclass(frozen=True)
class Item:
    """
    One unit of work: a request document and where it came from.

    Attributes
    ----------
    key : str
        The output's key (see the module docstring).
    index : int
        Position in the input, from 0.
    source : str
        ``FILE:LINE`` or ``FILE``.
    document : object
        The parsed JSON (any JSON value; ``None`` when ``error`` is set).
    error : str or None
        Why the input could not be read or parsed.

    """

    key: str
    index: int
    source: str
    document: object = None
    error: str = None


@dataclass
class Summary:
    """What a batch did: counts by outcome, items skipped, seconds, interrupted or not."""

    total: int = 0
    skipped: int = 0
    outcomes: collections.Counter = field(default_factory=collections.Counter)
    seconds: float = 0.0
    interrupted: bool = False

    @property
    def done(self):
        """Return the number of items finished in this run."""
        return sum(self.outcomes.values())

    def line(self):
        """Return a one-line human summary."""
        counts = ', '.join(f'{k} {v}' for k, v in sorted(self.outcomes.items())) or 'none'
        rate = self.done / self.seconds if self.seconds > 0 else 0.0
        state = 'interrupted' if self.interrupted else 'complete'
        return (f'batch {state}: {self.done} of {self.total - self.skipped} items planned in '
                f'{self.seconds:.1f} s ({rate:.1f}/s): {counts}; {self.skipped} already in the '
                f'output')


def plan_item(item):
    """
    Plan one item: the task function of ``formclosure batch`` (runs in a worker).

    Parameters
    ----------
    item : Item
        Its ``document`` is planned, with a ``work_budget`` (``with_work_budget``) unless it
        sets its own; its ``error``, when set, is the result's message.

    Returns
    -------
    dict
        A ``grasp_result`` document (an ``invalid_request`` error result for an unreadable
        item). Never raises (``plan`` does not).

    Examples
    --------
    >>> plan_item(Item('k', 0, 'a.jsonl:1', error='not JSON'))['error']['code']
    'invalid_request'

    """
    if item.error is not None:
        return error_result('', 'invalid_request', item.error)
    return plan(with_work_budget(item.document))


def with_work_budget(document):
    """
    Return a request with its default ``work_budget``: ``WORK_UNITS_PER_SECOND`` per second.

    Of its ``time_budget_s`` (the built-in default when it has none); a document that sets
    ``work_budget`` (``null`` included), is no object, or has a time budget out of range (which
    ``plan`` then reports) is returned as it is.

    Examples
    --------
    >>> with_work_budget({'time_budget_s': 2.0})['work_budget']
    500
    >>> with_work_budget({'work_budget': None})
    {'work_budget': None}

    """
    if not isinstance(document, dict) or 'work_budget' in document:
        return document
    seconds = document.get('time_budget_s', BUILTIN_DEFAULTS['time_budget_s'])
    if FIELD_RANGES['time_budget_s'].reason(seconds) is not None:
        return document
    return {**document, 'work_budget': max(1, int(WORK_UNITS_PER_SECOND * seconds))}


def failure_result(item, failure):
    """Return the error result of an item whose task failed: ``worker_died`` or ``internal_error``."""
    document = item.document if isinstance(item.document, dict) else {}
    request_id = document.get('request_id')
    code = 'worker_died' if failure.kind == 'worker_died' else 'internal_error'
    return error_result(request_id if isinstance(request_id, str) else '', code,
                        f'{failure.kind}: {failure.message}')


def read_items(paths, base=None, exclude=()):
    """
    Return the items of JSON-lines files and folders, keyed (see the module docstring).

    Parameters
    ----------
    paths : list of str
        JSON-lines files and folders.
    base : str, optional
        Folder that relative mesh paths are taken against (default: the current folder).
    exclude : iterable of str
        Files that are no input even inside a folder given (the output file).

    Raises
    ------
    InvalidDocument
        When a path does not exist (a typo is not an item).

    """
    base = os.getcwd() if base is None else base
    skip = {os.path.realpath(path) for path in exclude}
    entries = [entry for path in paths for entry in _entries(path, skip)]
    items = [_parsed(index, source, text, error, base)
             for index, (source, text, error) in enumerate(entries)]
    return _keyed(items)


def _entries(path, skip):
    """Yield ``(source, text, error)`` for every request in a file or folder."""
    path = Path(os.path.normpath(path))
    if path.is_dir():
        found = sorted(p for p in path.rglob('*') if p.suffix in (DOCUMENT_SUFFIX, LINES_SUFFIX)
                       and not p.is_dir() and os.path.realpath(p) not in skip)
        for child in found:
            yield from (_lines(child) if child.suffix == LINES_SUFFIX else _document(child))
    elif path.exists():
        yield from (_document(path) if path.suffix == DOCUMENT_SUFFIX else _lines(path))
    else:
        raise InvalidDocument(f'{path}: no such file or folder')


def _document(path):
    try:
        yield str(path), path.read_text(encoding='utf-8'), None
    except (OSError, UnicodeDecodeError) as exc:
        yield str(path), None, f'cannot read {path}: {_reason(exc)}'


def _lines(path):
    try:
        with open(path, encoding='utf-8') as handle:
            for number, text in enumerate(handle, 1):
                if text.strip():
                    yield f'{path}:{number}', text, None
    except (OSError, UnicodeDecodeError) as exc:
        yield str(path), None, f'cannot read {path}: {_reason(exc)}'


def _reason(exc):
    return exc.strerror if isinstance(exc, OSError) and exc.strerror else str(exc)


def _parsed(index, source, text, error, base):
    """Return an item (key still its source) with its document parsed, paths made absolute."""
    if error is None:
        try:
            document = _absolute_mesh_path(parse_json(text), base)
            return Item(source, index, source, document)
        except FormClosureError as exc:
            error = f'{source}: {exc.message}'
    return Item(source, index, source, error=error)


def _absolute_mesh_path(document, base):
    if isinstance(document, dict) and isinstance(document.get('mesh_path'), str):
        document['mesh_path'] = os.path.join(base, document['mesh_path'])
    return document


def _request_id(item):
    document = item.document
    if isinstance(document, dict) and isinstance(document.get('request_id'), str):
        return document['request_id'] or None
    return None


def _keyed(items):
    """Key each item by its request_id when it is unique (and no source), else by source."""
    ids = collections.Counter(_request_id(item) for item in items)
    sources = {item.source for item in items}
    out = []
    for item in items:
        rid = _request_id(item)
        unique = rid is not None and ids[rid] == 1 and rid not in sources
        out.append(dataclasses.replace(item, key=rid) if unique else item)
    return out


def output_line(item, value):
    """Return the output line (a dict) of an item and its task's outcome."""
    line = {'key': item.key, 'index': item.index, 'source': item.source}
    if isinstance(value, Failure):
        value = failure_result(item, value)
    line['result'] = value
    return line


def line_text(line):
    """Return a line as JSON text without a newline (no NaN: strict parsers refuse it)."""
    try:
        return json.dumps(line, allow_nan=False)
    except ValueError as exc:
        result = error_result(line['result'].get('request_id', ''), 'internal_error',
                              f'the result is not JSON: {exc}')
        return json.dumps(dict(line, result=result))


def outcome_of(line):
    """Return a line's outcome word: its error code, else its status."""
    result = line['result']
    if isinstance(result.get('error'), dict):  # grasp_result errors and bare error documents
        return result['error']['code']
    return result.get('status', 'done')


class Output:
    """
    The output file, appended to one whole line at a time.

    Parameters
    ----------
    path : str
    resume : bool
        Keep the lines there (their keys are ``done``); else the file must be absent or empty,
        unless ``overwrite``.
    overwrite : bool
        Start the file again.

    Raises
    ------
    InvalidDocument
        The file has lines but neither ``resume`` nor ``overwrite`` is set, or a line other than
        the last is not a JSON object with a ``key``.

    """

    def __init__(self, path, *, resume=False, overwrite=False):
        self.path = str(path)
        self.done = set()
        if resume:
            self.done = self._keys_after_repair()
        elif os.path.exists(self.path) and os.path.getsize(self.path) and not overwrite:
            raise InvalidDocument(f'{self.path} exists: --resume continues it, --overwrite '
                                  f'starts it again')
        flags = os.O_WRONLY | os.O_CREAT | os.O_APPEND | (0 if resume else os.O_TRUNC)
        self._fd = os.open(self.path, flags, 0o644)

    def _keys_after_repair(self):
        """Return the keys of the lines there; cut a torn last line (no newline) off."""
        try:
            with open(self.path, 'rb') as handle:
                data = handle.read()
        except FileNotFoundError:
            return set()
        end = data.rfind(b'\n') + 1
        if end < len(data):
            LOGGER.warning('%s: removing a torn last line (%d bytes)', self.path, len(data) - end)
            os.truncate(self.path, end)
        keys = set()
        for number, text in enumerate(data[:end].splitlines(), 1):
            if text.strip():
                keys.add(_key_of(text, f'{self.path}:{number}'))
        return keys

    def write(self, text):
        """Append one line (``text`` has no newline) with one ``write``."""
        data = (text + '\n').encode('utf-8')
        while data:  # a regular file takes it whole; the loop is for a short write all the same
            data = data[os.write(self._fd, data):]

    def close(self):
        """Close the file."""
        os.close(self._fd)


def _key_of(text, where):
    try:
        line = json.loads(text)
        return line['key']
    except (ValueError, TypeError, KeyError):
        raise InvalidDocument(f'{where} is not an output line (a JSON object with a "key"); '
                              f'fix or remove it before resuming') from None


def run_batch(items, output, engine, *, task=plan_item, progress=None):
    """
    Run ``task`` on the items not yet in ``output``; append one line per item as it finishes.

    Parameters
    ----------
    items : list of Item
        All the input's items (``read_items``); those in ``output.done`` are skipped.
    output : Output
        Where each finished item's line is appended.
    engine : ProcessEngine or RayEngine
        Entered (``with engine:``).
    task : callable
        ``task(item) -> result document``, module-level (the workers import it).
    progress : bool, optional
        Show a progress bar (tqdm, on stderr: rate and time left); default: when stderr is a
        terminal.

    Returns
    -------
    Summary
        ``interrupted`` when Ctrl-C stopped it: the finished items are in the output, the running
        ones are not (``--resume`` plans them).

    """
    todo = [item for item in items if item.key not in output.done]
    summary = Summary(total=len(items), skipped=len(items) - len(todo))
    start = time.perf_counter()
    bar = _progress_bar(len(todo), progress)
    try:
        for item, value in engine.run(task, todo):
            line = output_line(item, value)
            output.write(line_text(line))
            summary.outcomes[outcome_of(line)] += 1
            bar.update()
    except KeyboardInterrupt:
        summary.interrupted = True
        engine.abort()
    finally:
        bar.close()
        summary.seconds = time.perf_counter() - start
    return summary


def _progress_bar(total, progress):
    from tqdm import tqdm
    # disable=None: tqdm's own test, on when its stream is a terminal
    return tqdm(total=total, unit='item', disable=None if progress is None else not progress,
                smoothing=0.05, dynamic_ncols=True)


def sort_output(path):
    """
    Rewrite an output file in input order (by ``index``), atomically.

    The lines are read whole into memory; the file is replaced by ``os.replace``.
    """
    with open(path, encoding='utf-8') as handle:
        lines = [text for text in handle if text.strip()]
    lines.sort(key=lambda text: json.loads(text)['index'])
    temporary = f'{path}.sorting'
    with open(temporary, 'w', encoding='utf-8') as handle:
        handle.writelines(lines)
    os.replace(temporary, path)
