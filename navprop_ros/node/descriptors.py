# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The node's parameters as ROS sees them: descriptors from the declarations, plain values.

Every parameter is declared once (:mod:`navprop_ros.core.sensors.parameters`);
:func:`descriptor` gives its ROS ``ParameterDescriptor`` (description, unit,
range, choices), :func:`as_declared` lets an integer through where a float is
declared, and :func:`plain` turns a ROS parameter value into the plain Python
value :func:`navprop_ros.pipeline.params.validate` judges.
"""


from rcl_interfaces.msg import (  # type: ignore[import-untyped]
    FloatingPointRange, IntegerRange, ParameterDescriptor)
from rclpy.parameter import Parameter

from navprop_ros.core.sensors.parameters import Declaration
from navprop_ros.pipeline import params as params_mod

__all__ = ['DECLARED', 'descriptor', 'plain', 'as_declared']

#: every declared parameter, by name
DECLARED = {spec.name: spec for spec in params_mod.SCHEMA}


def descriptor(spec: Declaration) -> ParameterDescriptor:
    """Return the ROS descriptor of a declared parameter: description, unit, range."""
    unit = f' [{spec.unit}]' if spec.unit else ''
    desc = ParameterDescriptor(description=spec.description + unit)
    if spec.choices:
        desc.additional_constraints = 'one of: ' + ', '.join(spec.choices)
    if spec.low is None or spec.high is None:
        return desc
    if spec.kind == 'int':
        desc.integer_range = [IntegerRange(from_value=int(spec.low), to_value=int(spec.high),
                                           step=1)]
    elif spec.kind == 'float':
        desc.floating_point_range = [FloatingPointRange(from_value=float(spec.low),
                                                        to_value=float(spec.high))]
    elif spec.kind == 'floats':
        desc.additional_constraints = (f'{spec.length} numbers, each in '
                                       f'[{spec.low:g}, {spec.high:g}]'
                                       + (' (a 1-sigma)' if spec.sigma else ''))
    return desc


def plain(value: object) -> object:
    """Return a parameter value as plain Python (arrays as lists)."""
    tolist = getattr(value, 'tolist', None)
    if tolist is not None:
        return tolist()
    return list(value) if isinstance(value, tuple) else value


def _parameter(name: str, type_: Parameter.Type, value: object) -> Parameter:
    """Return a ROS parameter (rclpy's constructor has no annotations)."""
    return Parameter(name, type_, value)  # type: ignore[no-untyped-call]


def as_declared(param: Parameter) -> Parameter:
    """Return ``param`` with an integer (or integer list) given for floats as floats.

    Lets ``ros2 param set /navprop alert.threshold_m 1000`` through to the
    range checks, as a parameter file with ``threshold_m: 1000`` is.
    """
    spec = DECLARED.get(param.name)
    if spec is None:
        return param
    if spec.kind == 'float' and param.type_ == Parameter.Type.INTEGER:
        return _parameter(param.name, Parameter.Type.DOUBLE, float(param.value))
    if spec.kind == 'floats' and param.type_ == Parameter.Type.INTEGER_ARRAY:
        return _parameter(param.name, Parameter.Type.DOUBLE_ARRAY,
                          [float(v) for v in param.value])
    return param
