"""
The parameter schema's rows as ROS parameters: descriptors, declaration, live changes.

Design note. A node declares the rows :data:`mr_adaptive_control.params.NODES` lists for it
(:func:`declare`): each with a descriptor carrying the description and unit, the range
``ros2 param describe`` shows, the rule a range cannot say, and ``read_only`` for the rows that
only take effect on restart. Values are validated once, by the row; an integer given for a
float row (YAML's ``2`` for ``2.0``, ``ros2 param set v 2``) is taken as the float.

A set (:class:`LiveParameters`) is refused, naming the ROS parameter, when a row refuses the
value or the node refuses the result; an accepted one goes to the node, which takes ``live``
rows at once (its algorithm continues with what it has learned) and keeps ``next_run`` rows
for the next run. ``restart`` rows are read-only.
"""

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rcl_interfaces.msg import SetParametersResult
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.exceptions import ParameterException
from rclpy.parameter import Parameter

from mr_adaptive_control import params
from mr_adaptive_control.core.validation import ConfigError


def descriptor(row):
    """Return the ParameterDescriptor of schema row ``row``."""
    unit = f' ({row.unit})' if row.unit else ''
    when = {'restart': 'read-only: set at start',
            'next_run': 'a change takes effect at the next run',
            'live': 'a change takes effect at once, learned state kept'}[row.change]
    desc = ParameterDescriptor(name=row.name, description=f'{row.description}{unit}; {when}',
                               read_only=row.read_only, additional_constraints=row.rule)
    if row.low is not None:
        if isinstance(row.default, float):
            desc.floating_point_range = [FloatingPointRange(
                from_value=float(row.low), to_value=float(row.high), step=0.0)]
        elif isinstance(row.default, int) and not isinstance(row.default, bool):
            desc.integer_range = [IntegerRange(from_value=int(row.low), to_value=int(row.high),
                                               step=1)]
    return desc


def _override(node, name):
    # read only: rclpy has no public getter for the overrides a declaration will use
    override = node._parameter_overrides.get(name)
    return None if override is None else override.value


def declare(node, names):
    """
    Declare the schema rows ``names`` on ``node``; return {name: value}, validated.

    Raises ConfigError naming the parameter for a wrong type, range or rule.
    """
    values = {}
    for name in names:
        row = params.PARAMETERS[name]
        given = _override(node, name)
        coerced = row.coerce(given) if given is not None else None
        try:
            if coerced is not None and type(coerced) is not type(given):
                node.declare_parameter(name, coerced, descriptor(row), ignore_override=True)
            else:
                node.declare_parameter(name, row.default, descriptor(row))
        except InvalidParameterTypeException:
            raise ConfigError(f'{name} must be of type {type(row.default).__name__}, '
                              f'got {given!r}') from None
        except InvalidParameterValueException:
            raise ConfigError(f'{name} must be in [{row.low}, {row.high}], '
                              f'got {given!r}') from None
        except ParameterException as exc:
            raise ConfigError(f'{name}: {exc}') from None
        values[name] = row.validate(node.get_parameter(name).value)
    params.check_together(values)
    return values


class LiveParameters:
    """
    Validate and apply ``ros2 param set`` on a node's declared rows.

    ``prepare(values, changed)`` gets the would-be values and the names that change; it
    returns what the node needs to take them (its core objects rebuilt, say) or raises
    ConfigError to refuse them. Once rclpy has accepted the set, ``apply(values, prepared)``
    takes it. ``values`` is updated in place.
    """

    def __init__(self, node, names, values, prepare=None, apply=None):
        self.rows = {name: params.PARAMETERS[name] for name in names}
        self.values = values
        self.prepare = prepare
        self.apply = apply
        self._accepted = None
        node.add_pre_set_parameters_callback(self._coerce)
        node.add_on_set_parameters_callback(self._check)
        node.add_post_set_parameters_callback(self._take)

    def _coerce(self, parameters):
        """Take an integer for a float row (``ros2 param set`` parses 2 as an integer)."""
        out = []
        for param in parameters:
            row = self.rows.get(param.name)
            if row is not None and param.value is not None:
                value = row.coerce(param.value)
                if type(value) is not type(param.value):
                    param = Parameter(param.name, value=value)
            out.append(param)
        return out

    def _check(self, parameters):
        candidate = dict(self.values)
        changed = []
        try:
            for param in parameters:
                row = self.rows.get(param.name)
                if row is not None:
                    candidate[param.name] = row.validate(param.value)
                    changed.append(param.name)
            params.check_together(candidate)
            prepared = self.prepare(candidate, changed) if self.prepare else None
        except ConfigError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        except Exception as exc:  # noqa: B902 - a builder bug must not kill the node
            return SetParametersResult(successful=False, reason=f'{type(exc).__name__}: {exc}')
        self._accepted = (candidate, prepared)
        return SetParametersResult(successful=True)

    def _take(self, parameters):
        if self._accepted is None:
            return
        candidate, prepared = self._accepted
        self._accepted = None
        self.values.update(candidate)
        if self.apply is not None:
            self.apply(dict(self.values), prepared)
