"""
The node's parameters: one table of specifications and module-level validators.

Nothing here imports rclpy, so every check is testable without a node (as
``demo_nodes_py``'s ``check_parameter``). ``node.py`` turns ``SPECS`` into ROS parameter
descriptors with ranges, calls ``check_parameters`` from its on-set callback (an invalid set is
rejected with the returned reason), with ``check_combination`` on the values the set would leave,
and applies ``PlannerSettings`` in its post-set callback.

Units: ``friction_coefficient`` is Coulomb's mu (dimensionless, >= 0); ``torsional_friction``
(soft contacts' torque about the normal per unit normal force) is in mesh units;
``time_budget_s`` and ``solver_grace_s`` are in seconds; ``max_mesh_bytes`` in bytes;
``max_mesh_faces`` counts mesh triangles.
"""

from dataclasses import dataclass
import math
from pathlib import Path
from typing import Mapping, Optional, Tuple

from formclosure_core import DEFAULT_CACHE_BYTES, FIELD_RANGES, Range
from formclosure_core.documents.plan import BUILTIN_DEFAULTS, conflicting_defaults

METHODS = ('default', 'search', 'potential')
CONTACT_MODELS = ('point', 'soft', 'frictionless')
# Covers a cold load of a mesh at the default max_mesh_faces: measured here (2 cores), an
# 81,920-triangle sphere took 7 s and a 327,680-triangle one 53 s, so about 26 s at 200,000.
DEFAULT_SOLVER_GRACE_S = 60.0
KINDS = ('double', 'integer', 'string', 'string_array', 'bool')
TOPIC_PARAMETERS = ('robot_description_topic', 'joint_states_topic')


@dataclass(frozen=True)
class ParameterSpec:
    """
    One declared parameter.

    Attributes
    ----------
    name : str
        ROS parameter name.
    kind : str
        One of ``KINDS``.
    default : object
        Default value (``None`` for ``allowed_mesh_dirs``: computed at start, see
        ``default_allowed_dirs``).
    description : str
        Shown by ``ros2 param describe``.
    limits : formclosure_core.Range, optional
        The range of a numeric parameter, also declared in the descriptor (closed there: an open
        low bound is refused by ``check_parameter``). Request fields' ranges come from
        ``formclosure_core.FIELD_RANGES``, the planner's own table.
    choices : tuple of str
        Allowed values of a string parameter (empty: any).
    read_only : bool
        Set at start only (``--ros-args -p``); later sets are refused by rclpy.

    """

    name: str
    kind: str
    default: object
    description: str
    limits: Optional[Range] = None
    choices: Tuple[str, ...] = ()
    read_only: bool = False


SPECS = (
    ParameterSpec('friction_coefficient', 'double', BUILTIN_DEFAULTS['friction_coefficient'],
                  'Default Coulomb friction coefficient mu (dimensionless).',
                  FIELD_RANGES['friction_coefficient']),
    ParameterSpec('cone_edges', 'integer', BUILTIN_DEFAULTS['cone_edges'],
                  'Default number m of friction pyramid edges.', FIELD_RANGES['cone_edges']),
    ParameterSpec('contact_model', 'string', BUILTIN_DEFAULTS['contact_model'],
                  'Default contact model: point | soft | frictionless (soft: friction plus a '
                  'torque about the normal up to torsional_friction times the normal force).',
                  choices=CONTACT_MODELS),
    ParameterSpec('torsional_friction', 'double', BUILTIN_DEFAULTS['torsional_friction'],
                  'Default torsional friction coefficient of soft contacts, mesh units.',
                  FIELD_RANGES['torsional_friction']),
    ParameterSpec('method', 'string', BUILTIN_DEFAULTS['method'],
                  'Default synthesis method: default | search | potential.', choices=METHODS),
    ParameterSpec('object_frame', 'string', 'object',
                  'header.frame_id of the outputs when a request has no frame_id.'),
    ParameterSpec('allowed_mesh_dirs', 'string_array', None,
                  'Folders a mesh path must resolve into (symlinks resolved); relative entries '
                  'are taken against the working directory. Default: the working directory '
                  'and the bundled examples folder.'),
    ParameterSpec('max_mesh_bytes', 'integer', 64 * 1024 * 1024,
                  'Mesh files larger than this (bytes) are refused before loading.',
                  Range(1, 1 << 40, integer=True)),
    ParameterSpec('max_mesh_faces', 'integer', 200_000,
                  'Meshes with more triangles than this are refused.',
                  Range(4, 100_000_000, integer=True)),
    ParameterSpec('mesh_cache_bytes', 'integer', DEFAULT_CACHE_BYTES,
                  'Object models kept loaded (least recently used dropped first), bytes of '
                  'memory by their estimate; each solver process keeps its own.',
                  Range(1 << 20, 1 << 40, integer=True)),
    ParameterSpec('time_budget_s', 'double', BUILTIN_DEFAULTS['time_budget_s'],
                  'Default time budget of one request, seconds.', FIELD_RANGES['time_budget_s']),
    ParameterSpec('piece_gap', 'double', BUILTIN_DEFAULTS['piece_gap'],
                  'Default piece_gap: slits between pieces of a mesh file narrower than this '
                  'fraction of its bounding-box diagonal are closed (0: only overlapping or '
                  'touching pieces are united).', FIELD_RANGES['piece_gap']),
    ParameterSpec('slip_tolerance', 'double', BUILTIN_DEFAULTS['slip_tolerance'],
                  'Default slip_tolerance, mesh units: every free finger of an answer must have '
                  'a certified slip radius of at least this (0: no constraint).',
                  FIELD_RANGES['slip_tolerance']),
    ParameterSpec('contact_regions', 'bool', BUILTIN_DEFAULTS['contact_regions'],
                  'Default contact_regions: certify each contact\'s region and slip radius '
                  '(false: the regions are the contacts, about 40 % less time a cached request; '
                  'not with objective robust, and refused beside a slip_tolerance above 0).'),
    ParameterSpec('max_queue', 'integer', 32,
                  'Requests waiting for the solver beyond this are answered at once with '
                  'error code busy.', Range(1, 100_000, integer=True)),
    ParameterSpec('publish_markers', 'bool', True,
                  'Publish grasp_markers (contacts, friction pyramids, free faces) for RViz.'),
    ParameterSpec('solver_processes', 'integer', 1,
                  'Requests solved at once: 1 solves on a thread of the node; n > 1 starts n '
                  'solver child processes (use up to the number of cores). Read-only.',
                  Range(1, 64, integer=True),
                  read_only=True),
    ParameterSpec('solver_grace_s', 'double', DEFAULT_SOLVER_GRACE_S,
                  'Seconds a solver child process may take beyond a request\'s time_budget_s '
                  '(mesh loading counts against it) before it is killed and restarted and the '
                  'request answered internal_error; applies with solver_processes > 1 only (a '
                  'solver thread cannot be stopped).', Range(0.0, 3600.0, low_open=True)),
    ParameterSpec('robot_description_topic', 'string', 'robot_description',
                  'Topic of the hand\'s URDF (std_msgs/String, transient local, as '
                  'robot_state_publisher publishes it), used for requests whose hand block has '
                  'no urdf. Read-only.', read_only=True),
    ParameterSpec('joint_states_topic', 'string', 'joint_states',
                  'Topic of sensor_msgs/JointState whose latest value of each joint fills in '
                  'the joint positions a request\'s hand block leaves out. Read-only.',
                  read_only=True),
)
SPEC_BY_NAME = {spec.name: spec for spec in SPECS}


def default_allowed_dirs():
    """
    Return the default ``allowed_mesh_dirs``: the bundled examples folder only.

    Not the working directory: ``ros2 run`` is often started from ``$HOME`` or ``/``, which would
    open the whole tree to reading. The examples folder sits beside ``msg_schemas`` in every
    install mode (source tree, ``share/formclosure_ros`` of a pip or colcon install). Only a broken
    install without it falls back to ``'.'`` (the parameter must name a folder).
    """
    from formclosure_core.documents import schemas  # the core finds the share folder in every mode
    try:
        examples = schemas.schema_dir().parent / 'examples'
    except FileNotFoundError:
        return ['.']
    return [str(examples)] if examples.is_dir() else ['.']


def _check_kind(spec, value):
    if spec.kind == 'double':
        ok = isinstance(value, (int, float)) and not isinstance(value, bool)
        return None if ok and math.isfinite(value) else 'must be a finite number'
    if spec.kind == 'integer':
        ok = isinstance(value, int) and not isinstance(value, bool)
        return None if ok else 'must be an integer'
    if spec.kind == 'bool':
        return None if isinstance(value, bool) else 'must be true or false'
    if spec.kind == 'string':
        return None if isinstance(value, str) else 'must be a string'
    ok = isinstance(value, (list, tuple)) and all(isinstance(v, str) for v in value)
    return None if ok else 'must be a list of strings'


def _check_range(spec, value):
    if spec.limits is not None:
        reason = spec.limits.reason(value)
        if reason is not None:
            return reason
    if spec.choices and value not in spec.choices:
        return f'must be one of {", ".join(spec.choices)} (got {value!r})'
    return None


def _check_frame(value):
    if not value or value != value.strip() or any(c.isspace() for c in value):
        return 'must be a non-empty frame id without spaces'
    if value.startswith('/'):
        return 'must not start with "/" (tf2 frame ids have no leading slash)'
    return None


def _check_dirs(value):
    if not value:
        return 'must name at least one folder'
    for entry in value:
        if not entry or not Path(entry).expanduser().is_dir():
            return f'{entry!r} is not an existing folder'
    return None


def check_parameter(name, value):
    """
    Check one parameter value.

    Parameters
    ----------
    name : str
        A name from ``SPECS``.
    value : object
        The proposed value (Python types as rclpy gives them).

    Returns
    -------
    str or None
        ``None`` when valid, else the reason, starting with the parameter name.

    Examples
    --------
    >>> check_parameter('cone_edges', 2)
    'cone_edges: must be >= 3 (got 2)'
    >>> check_parameter('method', 'search') is None
    True

    """
    spec = SPEC_BY_NAME.get(name)
    if spec is None:
        return f'{name}: unknown parameter'
    reason = _check_kind(spec, value)
    if reason is None and spec.kind in ('double', 'integer', 'string'):
        reason = _check_range(spec, value)
    if reason is None and name == 'object_frame':
        reason = _check_frame(value)
    if reason is None and name == 'allowed_mesh_dirs':
        reason = _check_dirs(value)
    if reason is None and name in TOPIC_PARAMETERS and not value.strip():
        reason = 'must be a non-empty topic name'
    return None if reason is None else f'{name}: {reason}'


def check_parameters(values):
    """
    Check a set of parameter values; return the reasons joined by ``'; '`` or ``None``.

    Each value alone (``check_parameter``), then, when all pass, the request defaults among them
    together (``check_combination``; the others at their built-in defaults).

    Parameters
    ----------
    values : Mapping[str, object]
        Name -> proposed value; names not in ``SPECS`` are rejected.

    """
    reasons = [check_parameter(name, value) for name, value in values.items()]
    reasons = [r for r in reasons if r is not None]
    return '; '.join(reasons) if reasons else check_combination(values)


def check_combination(values):
    """
    Return why request defaults cannot serve together, or None.

    A request relying on them would be refused every time (``plan.conflicting_defaults``:
    ``contact_regions`` false with a ``slip_tolerance`` above 0; the paper's methods with a soft
    or frictionless default contact model). Names missing from ``values`` take the built-in
    defaults; names that are not request fields are left out.

    Examples
    --------
    >>> check_combination({'contact_regions': False, 'slip_tolerance': 0.0}) is None
    True
    >>> check_combination({'method': 'search', 'contact_model': 'soft'})[:7]
    'method:'

    """
    fields = {name: value for name, value in values.items() if name in BUILTIN_DEFAULTS}
    reasons = [f'{name}: every request relying on these defaults would be refused: {why}'
               for name, why in conflicting_defaults(fields)]
    return '; '.join(reasons) if reasons else None


@dataclass(frozen=True)
class PlannerSettings:
    """
    A validated, complete set of the node's parameters.

    Attributes mirror ``SPECS`` (``allowed_mesh_dirs`` as a tuple of resolved absolute paths).
    """

    friction_coefficient: float
    cone_edges: int
    contact_model: str
    torsional_friction: float
    method: str
    object_frame: str
    allowed_mesh_dirs: Tuple[str, ...]
    max_mesh_bytes: int
    max_mesh_faces: int
    mesh_cache_bytes: int
    time_budget_s: float
    piece_gap: float
    slip_tolerance: float
    contact_regions: bool
    max_queue: int
    publish_markers: bool
    solver_processes: int
    solver_grace_s: float
    robot_description_topic: str
    joint_states_topic: str

    @classmethod
    def from_mapping(cls, values: Mapping[str, object]):
        """
        Build settings from a complete mapping of parameter values.

        Raises
        ------
        ValueError
            With the reasons from ``check_parameters``, or when a name is missing.

        """
        missing = [spec.name for spec in SPECS if spec.name not in values]
        reason = check_parameters(values)
        if reason is None and missing:
            reason = f"missing: {', '.join(missing)}"
        if reason is not None:
            raise ValueError(reason)
        fields = dict(values)
        fields['friction_coefficient'] = float(fields['friction_coefficient'])
        fields['torsional_friction'] = float(fields['torsional_friction'])
        fields['time_budget_s'] = float(fields['time_budget_s'])
        fields['piece_gap'] = float(fields['piece_gap'])
        fields['slip_tolerance'] = float(fields['slip_tolerance'])
        fields['solver_grace_s'] = float(fields['solver_grace_s'])
        fields['allowed_mesh_dirs'] = tuple(
            str(Path(d).expanduser().resolve()) for d in fields['allowed_mesh_dirs'])
        return cls(**fields)

    def mesh_limits(self):
        """Return the mesh cache's limits: dirs, max bytes and faces a file, cache bytes."""
        return (self.allowed_mesh_dirs, self.max_mesh_bytes, self.max_mesh_faces,
                self.mesh_cache_bytes)

    def planner_defaults(self):
        """Return the request-field defaults handed to ``plan(defaults=...)``."""
        return {'friction_coefficient': self.friction_coefficient,
                'cone_edges': self.cone_edges,
                'contact_model': self.contact_model,
                'torsional_friction': self.torsional_friction,
                'method': self.method,
                'time_budget_s': self.time_budget_s,
                'piece_gap': self.piece_gap,
                'slip_tolerance': self.slip_tolerance,
                'contact_regions': self.contact_regions}
