# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The node's parameters: names, defaults, ranges, validation and loading.

One schema serves the node (which declares each entry with a
``ParameterDescriptor``) and the tools (which read the same
``config/*.yaml`` files in the ``ros__parameters`` format). Datasheet units
are in the names; :func:`engine_config` converts to SI. Nothing here imports
rclpy.
"""

from dataclasses import replace
from pathlib import Path
from typing import Any, TYPE_CHECKING

import numpy as np
import yaml  # type: ignore[import-untyped]

from navprop_ros.core.engine.config import AlertConfig, EngineConfig, ModelFactory
from navprop_ros.core.engine.results import Linearisation
from navprop_ros.core.errors import ConfigError
from navprop_ros.core.models.model import ErrorModel, Kinematics
from navprop_ros.core.sensors.parameters import (DECLARATIONS, Declaration, declaration,
                                                 ERROR_SOURCES)
from navprop_ros.core.sensors.intervals import (check_intervals, interval_sources,
                                                overbounding_values)
from navprop_ros.core.sensors.sources import SourceCoefficients
from navprop_ros.core.frames.rotations import check_rotation, mat_from_rpy
from navprop_ros.core.statistics.probability import MIN_RISK
from navprop_ros.pipeline.rcl_yaml import (bounded_events, matches_node, MAX_BYTES,
                                           node_parameters, read_rcl_yaml, read_yaml_text,
                                           YAML_LOADER)
from navprop_ros.core.sensors.units import DEG

if TYPE_CHECKING:  # the full model is imported when it is built
    from navprop_ros.core.models.full_model import FullModelConfig

__all__ = ['Declaration', 'SCHEMA', 'defaults', 'validate', 'engine_config', 'load_params_file',
           'node_fqn',
           'read_params_file',
           'mounting_matrix', 'NODE_NAME', 'read_yaml_mapping', 'full_model_config',
           'IGNORED', 'alert_config', 'unbudgeted_sources', 'unbudgeted_text',
           'interval_text']

NODE_NAME = 'navprop'
#: the node's parameters (declared in :mod:`navprop_ros.core.sensors.parameters`)
SCHEMA: tuple[Declaration, ...] = DECLARATIONS
#: parameters every ROS node has; accepted and left to rclpy
IGNORED = frozenset({'use_sim_time', 'start_type_description_service'})


def defaults() -> dict[str, Any]:
    """Return every parameter's default, by name."""
    return {spec.name: spec.default_value() for spec in SCHEMA}


def validate(values: dict[str, Any]) -> dict[str, Any]:
    """Check names, types, ranges and cross-parameter rules; fill in defaults.

    The node (its overrides at start and every ``set_parameters``) and the
    tools (a parameter file) judge their parameters with this function.

    Parameters
    ----------
    values : dict
        Parameter values by dotted name; missing names take their default,
        names in :data:`IGNORED` are left out.

    Returns
    -------
    dict
        The complete, coerced parameter set (integers given for floats are
        floats).

    Raises
    ------
    ConfigError
        ``"<key>: <reason>"`` for the first offending key (in declaration
        order; an unknown key first).
    """
    given = {k: v for k, v in values.items() if k not in IGNORED}
    for name in sorted(given):
        declaration(name)  # "<name>: unknown parameter"
    merged = defaults()
    merged.update(given)
    out = {spec.name: spec.check(merged[spec.name]) for spec in SCHEMA}
    check_rotation(np.array(out['triad.matrix']).reshape(3, 3), name='triad.matrix')
    if out['fix.mode'] == 'filter' and out['model'] != 'full':
        raise ConfigError("fix.mode: filter needs model: full; the report model only models a "
                          "navigator that resets its position (fix.mode: reset)")
    _check_frame_id(out['frame_id'])
    check_intervals(out)
    _check_integrity(out)
    if out['alert.warn_before_s'] > out['alert.lookahead_s']:
        raise ConfigError(f"alert.warn_before_s: {out['alert.warn_before_s']:g} exceeds "
                          f"alert.lookahead_s = {out['alert.lookahead_s']:g}")
    return out


def _check_integrity(values: dict[str, Any]) -> None:
    """Refuse an integrity risk too small to keep, or an alert on a protection level that is off."""
    risk = values['integrity.risk']
    if 0.0 < risk < MIN_RISK:
        raise ConfigError(f'integrity.risk: {risk:g} is below {MIN_RISK:g} (1 - risk would keep '
                          'too few of its digits); 0 turns it off')
    if values['alert.quantity'] == 'protection_level' and risk == 0.0:
        raise ConfigError("alert.quantity: 'protection_level' needs integrity.risk > 0 (0 turns "
                          'the protection level off)')


#: the longest ``frame_id`` accepted, characters
MAX_FRAME_ID_LENGTH = 256


def _check_frame_id(frame_id: str) -> None:
    """Refuse an empty, overlong or unprintable ``frame_id``."""
    if not frame_id:
        raise ConfigError('frame_id: empty; name the ENU frame of ~/covariance (e.g. map)')
    if len(frame_id) > MAX_FRAME_ID_LENGTH:
        raise ConfigError(f'frame_id: {len(frame_id)} characters, more than '
                          f'{MAX_FRAME_ID_LENGTH}')
    if not frame_id.isprintable() or any(c.isspace() for c in frame_id):
        raise ConfigError(f'frame_id: {frame_id!r} holds whitespace or control characters')


#: the error sources the report model holds (the others are the full model's)
_REPORT_SOURCES = frozenset({'sources.misalignment_arcsec', 'sources.initial_velocity_mps',
                             'sources.accel_bias_ug', 'sources.accel_scale_factor_ppm',
                             'sources.gyro_bias_dph'})


def unbudgeted_sources(values: dict[str, Any]) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """Return the error sources not in the budget: zero on every axis; not in the model.

    The second tuple holds the non-zero sources the model does not hold
    (``model: report`` holds only the report's sources and the initial
    velocity error).
    """
    intervals = interval_sources(values)
    zero = tuple(name for name in ERROR_SOURCES if not any(values[name])
                 and name not in intervals)
    report = values['model'] == 'report'
    unmodelled = tuple(name for name in ERROR_SOURCES if report and name not in zero
                       and name not in _REPORT_SOURCES)
    return zero, unmodelled


def unbudgeted_text(values: dict[str, Any]) -> str:
    """Return the line the node and the replay log at start: the sources not in the budget.

    Empty when every error source is in it.
    """
    zero, unmodelled = unbudgeted_sources(values)
    parts = []
    if zero:
        parts.append(f'{", ".join(zero)} (zero)')
    if unmodelled:
        parts.append(f'{", ".join(unmodelled)} (model report does not hold them)')
    return 'not in the budget: ' + '; '.join(parts) if parts else ''


def interval_text(values: dict[str, Any]) -> str:
    """Return the line the node and the replay log at start: the sources given as intervals.

    Empty when every source is a point.
    """
    names = interval_sources(values)
    if not names:
        return ''
    return ('intervals, overbounded over the box (docs/physics.md): '
            + ', '.join(n.removeprefix('sources.') for n in names))


def mounting_matrix(values: dict[str, Any]) -> np.ndarray:
    """Return ``mat_bi``: IMU frame to body frame, from ``imu.mounting_rpy_deg``."""
    roll, pitch, yaw = (float(v) * DEG for v in values['imu.mounting_rpy_deg'])
    return mat_from_rpy(roll, pitch, yaw)


#: FullModelConfig field -> parameter, beyond ``sources.<field>``
_FULL_MODEL_FIELDS = {
    'latitude_deg': 'position.latitude_deg', 'altitude_m': 'position.altitude_m',
    'earth_rate': 'full.earth_rate', 'coriolis': 'full.coriolis',
    'transport_rate': 'full.transport_rate', 'vertical_mode': 'vertical.mode',
    'baro_sigma_m': 'vertical.baro_sigma_m', 'alignment_mode': 'alignment.mode',
    'calibration_temperature_c': 'temperature.calibration_c',
}


def full_model_config(values: dict[str, Any]) -> 'FullModelConfig':
    """Return the :class:`~navprop_ros.core.models.full_model.FullModelConfig` of the parameters.

    Every ``sources.*`` parameter is the field of the same name, at the point
    that overbounds its interval; the others are mapped by ``_FULL_MODEL_FIELDS``.
    """
    from navprop_ros.core.models.full_model import FullModelConfig
    values = overbounding_values(values)
    kwargs: dict[str, Any] = {field: values[name] for field, name in _FULL_MODEL_FIELDS.items()}
    for spec in SCHEMA:
        if spec.name.startswith('sources.') and not spec.upper_end_of:
            kwargs[spec.name.removeprefix('sources.')] = tuple(values[spec.name])
    return FullModelConfig(**kwargs)


def alert_config(values: dict[str, Any]) -> AlertConfig:
    """Return the :class:`~navprop_ros.core.engine.config.AlertConfig` of validated parameters."""
    return AlertConfig(**{name.removeprefix('alert.'): value for name, value in values.items()
                          if name.startswith('alert.')}, risk=values['integrity.risk'])


def engine_config(values: dict[str, Any], *,
                  model_factory: ModelFactory | None = None) -> EngineConfig:
    """Build the engine's SI configuration from validated parameters.

    ``model: full`` builds :class:`~navprop_ros.core.models.full_model.FullModel`,
    linearised where the engine says (``position.*`` or the first fix),
    unless a ``model_factory`` is given. Sources given as intervals are
    replaced by the point that overbounds them
    (:func:`~navprop_ros.core.sensors.intervals.overbounding_values`).
    """
    values = overbounding_values(values)
    mat_bs = np.array(values['triad.matrix'], dtype=float).reshape(3, 3).T
    if model_factory is None and values['model'] == 'full':
        from navprop_ros.core.models.full_model import FullModel
        config = full_model_config(values)

        def model_factory(kin: Kinematics, where: Linearisation) -> ErrorModel:
            at = replace(config, latitude_deg=where.latitude_deg, altitude_m=where.altitude_m)
            return FullModel(at, mat_bs, kin)
    coefficients = SourceCoefficients.from_datasheet(
        misalignment_arcsec=values['sources.misalignment_arcsec'],
        accel_bias_ug=values['sources.accel_bias_ug'],
        accel_scale_factor_ppm=values['sources.accel_scale_factor_ppm'],
        gyro_bias_dph=values['sources.gyro_bias_dph'],
        initial_velocity_mps=values['sources.initial_velocity_mps'])
    alert = alert_config(values)
    return EngineConfig(coefficients=coefficients, mat_bs=mat_bs, alert=alert,
                        model_factory=model_factory,
                        publish_rate_hz=values['publish_rate_hz'],
                        substeps=int(values['propagation_substeps']),
                        fix_default_sigma_m=values['fix.default_sigma_m'],
                        fix_mode=values['fix.mode'],
                        max_dt_s=values['max_dt_s'], speed_hold_s=values['speed.hold_s'],
                        speed_max_mps=values['speed.max_mps'], mat_bi=mounting_matrix(values),
                        heading_from_imu=values['heading.source'] == 'imu',
                        max_future_s=values['max_future_s'],
                        imu_max_rate_rps=values['imu.max_rate_rps'],
                        imu_max_force_mps2=values['imu.max_force_mps2'],
                        fix_min_sigma_m=values['fix.min_sigma_m'],
                        fix_max_age_s=values['fix.max_age_s'],
                        latitude_deg=values['position.latitude_deg'],
                        altitude_m=values['position.altitude_m'],
                        temperature_range_c=values['temperature.plausible_c'])


#: the longest integer scalar read (int64 needs 20 characters; a longer one only costs time)
_MAX_INT_CHARS = 64


class _BoundedLoader(YAML_LOADER):  # type: ignore[misc]
    """PyYAML's safe loader (on libyaml's parser) refusing an integer of over 64 characters.

    ``int()`` of a long one, or of a sexagesimal ``1:2:...``, costs time
    quadratic in its length. The other limits are checked on the events
    before it runs (:func:`~navprop_ros.pipeline.rcl_yaml.bounded_events`).
    """

    def construct_bounded_int(self, node: Any) -> Any:
        """Construct an integer of at most :data:`_MAX_INT_CHARS` characters."""
        if len(node.value) > _MAX_INT_CHARS:
            raise yaml.constructor.ConstructorError(
                None, None, f'an integer of {len(node.value)} characters is refused (at most '
                f'{_MAX_INT_CHARS})', node.start_mark)
        return self.construct_yaml_int(node)


_BoundedLoader.add_constructor('tag:yaml.org,2002:int', _BoundedLoader.construct_bounded_int)


def _yaml_problem(exc: Exception) -> str:
    """Return a YAML error as one line: ``line L, column C: problem``."""
    mark = getattr(exc, 'problem_mark', None)
    problem = getattr(exc, 'problem', None) or ' '.join(str(exc).split())
    return problem if mark is None else f'line {mark.line + 1}, column {mark.column + 1}: ' \
        f'{problem}'


def read_yaml_mapping(path: Path, *, what: str, expected: str,
                      error: type[Exception] = ConfigError,
                      max_bytes: int = MAX_BYTES) -> dict[str, Any]:
    """Read a YAML file (UTF-8, at most ``max_bytes``, no aliases); it must hold a mapping.

    The limits are those of parameter files, by the same functions
    (:func:`~navprop_ros.pipeline.rcl_yaml.read_yaml_text` and
    :func:`~navprop_ros.pipeline.rcl_yaml.bounded_events`): a larger file,
    one that is not UTF-8, one with an alias, nesting deeper than
    :data:`~navprop_ros.pipeline.rcl_yaml.MAX_DEPTH`, more than
    :data:`~navprop_ros.pipeline.rcl_yaml.MAX_NODES` nodes or an integer of
    more than 64 characters is refused, never a traceback.

    Raises
    ------
    error
        ``"<path>: cannot read <what>: ..."`` or ``"<path>: expected <expected>"``.
    """
    try:
        text = read_yaml_text(path, what=what, max_bytes=max_bytes)
    except ConfigError as exc:
        raise error(str(exc)) from None
    try:
        for _ in bounded_events(text):  # the limits, before anything is built
            pass
        tree = yaml.load(text, Loader=_BoundedLoader)
    except yaml.YAMLError as exc:
        raise error(f'{path}: cannot read {what}: {_yaml_problem(exc)}') from None
    except (ValueError, OverflowError) as exc:  # a constructor's: a date such as 2024-13-45
        raise error(f'{path}: cannot read {what}: {exc}') from None
    if not isinstance(tree, dict):
        raise error(f'{path}: expected {expected}')
    return tree


def node_fqn(node_name: str = NODE_NAME, namespace: str = '/') -> str:
    """Return a node's fully qualified name: ``/ns/name`` (``/name`` in the root namespace)."""
    return namespace.rstrip('/') + '/' + node_name.lstrip('/')


def read_params_file(path: Path, *, node_name: str = NODE_NAME,
                     namespace: str = '/') -> dict[str, Any]:
    """Return the parameters a ``ros__parameters`` file sets for a node, by dotted name.

    The file is read as rcl reads it (:mod:`navprop_ros.pipeline.rcl_yaml`:
    ``1e4`` is a double, sections match ``/**``, ``/*``, plain and namespaced
    names), the matching sections applied in file order. Nothing is checked
    but the file itself (see :func:`load_params_file`).

    Raises
    ------
    ConfigError
        With the file name (and line), or when no section names the node.
    """
    sections = read_rcl_yaml(Path(path))
    fqn = node_fqn(node_name, namespace)
    if not any(matches_node(section.name, fqn) for section in sections):
        named = ', '.join(repr(section.name) for section in sections) or 'none'
        raise ConfigError(f"{path}: no '{node_name}: ros__parameters:' section for node {fqn} "
                          f"(sections: {named}; '/**' applies to every node)")
    return dict(node_parameters(sections, fqn))


def load_params_file(path: Path, *, node_name: str = NODE_NAME,
                     namespace: str = '/') -> dict[str, Any]:
    """Read a ``ros__parameters`` file as rcl reads it and validate it.

    The sections that match the node apply in file order
    (:func:`read_params_file`).

    Raises
    ------
    ConfigError
        With the file name and the offending key.
    """
    values = read_params_file(path, node_name=node_name, namespace=namespace)
    try:
        return validate(values)
    except ConfigError as exc:
        raise ConfigError(f'{path}: {exc}') from None


if __name__ == '__main__':
    # the README's parameter table: python -m navprop_ros.pipeline.params
    from navprop_ros.core.sensors.parameters import markdown_table
    print(markdown_table())
