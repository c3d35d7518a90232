# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Parameter files read as ROS 2's rcl_yaml_param_parser reads them.

The node's own values come from rcl (rclpy hands it the file); the tools read
the same file here, so both judge it alike. The rules are rcl's (Jazzy
``parse.c``), reproduced on PyYAML's event stream:

- a quoted scalar is a string; an unquoted one is, in this order, a bool
  (``true``/``True``/``TRUE``/``yes``/``y``/``on`` and their negatives, the
  exact spellings rcl lists), an integer (C ``strtol`` base 0: ``0x1f``,
  octal ``017``, decimal, within int64), a double (C ``strtod``: ``1e4``,
  ``.5``, ``inf``, hex floats, ``.nan``/``.inf``; an overflow or underflow
  is not a double), or else a string (``null`` and ``~`` included);
- an empty unquoted value is an error; a sequence holds scalars of one type;
- the keys above ``ros__parameters`` name the node (joined by ``/``); the
  keys below it nest parameter names (joined by ``.``); sections of one
  node name merge in file order;
- aliases are refused (rcl: "Will not support aliasing at line N"); an
  anchor alone (``&name``) is accepted and ignored, as rcl does.

The events come from libyaml, rcl's own parser (PyYAML's binding, when
built with it; PyYAML's Python parser otherwise), through
:func:`bounded_events`, which holds every YAML file read (parameters and
scenarios) to the limits: no alias (so no "billion laughs"), at most
:data:`MAX_DEPTH` levels of nesting and :data:`MAX_NODES` nodes.

Stricter than rcl, on purpose: a parameter given twice in one file, a
sequence nested in a sequence, an empty sequence, more than one YAML
document, files over :data:`MAX_BYTES`, nesting deeper than :data:`MAX_DEPTH` and
more than :data:`MAX_NODES` nodes are refused rather than silently resolved
or slowly read. A section name matches a fully qualified node name as rclcpp and
launch_ros match it: ``/*`` is one name component, ``/**`` any number.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator, Union

import yaml  # type: ignore[import-untyped]

from navprop_ros.core.errors import ConfigError

__all__ = ['MAX_BYTES', 'MAX_DEPTH', 'MAX_NODES', 'PARAMS_KEY', 'Scalar', 'Section', 'Value',
           'YamlLimitError', 'bounded_events', 'matches_node', 'node_parameters',
           'parse_rcl_yaml', 'read_rcl_yaml', 'read_yaml_text', 'rcl_scalar', 'YAML_LOADER']

#: the key between a node's name and its parameters
PARAMS_KEY = 'ros__parameters'
#: the largest parameter file read (a parameter file is a few kB)
MAX_BYTES = 1 << 20
#: the deepest nesting of mappings accepted
MAX_DEPTH = 32
#: the most nodes (scalars, sequences, mappings) in a file; the shipped files have < 250
MAX_NODES = 10_000
#: the PyYAML loader whose parser is libyaml's (rcl's), or PyYAML's own without it
YAML_LOADER = yaml.CSafeLoader if getattr(yaml, '__with_libyaml__', False) else yaml.SafeLoader

Scalar = Union[bool, int, float, str]
Value = Union[Scalar, list[bool], list[int], list[float], list[str]]

_TRUE = frozenset('Y y yes Yes YES true True TRUE on On ON'.split())
_FALSE = frozenset('N n no No NO false False FALSE off Off OFF'.split())
_SPECIAL = {f'{sign}.{word}': float(f'{sign}{word[0]}{word[1:].lower()}')
            for sign in ('', '+', '-') for word in ('inf', 'Inf', 'INF')}
_SPECIAL.update({f'.{word}': math.nan for word in ('nan', 'NaN', 'NAN')})
_C_SPACE = ' \t\n\v\f\r'
_INT = re.compile(r'([+-]?)(0[xX][0-9a-fA-F]+|0[0-7]*|[1-9][0-9]*)')
_DECIMAL = re.compile(r'[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?')
_HEX_FLOAT = re.compile(r'([+-]?)(0[xX](?:[0-9a-fA-F]+\.?[0-9a-fA-F]*|\.[0-9a-fA-F]+)'
                        r'(?:[pP][+-]?\d+)?)')
_INF_NAN = re.compile(r'[+-]?(inf|infinity|nan(\([0-9A-Za-z_]*\))?)', re.IGNORECASE)
_INT64 = (-(1 << 63), (1 << 63) - 1)
#: more significant digits than this (octal has the most: 22) overflow int64 in any base
_INT64_DIGITS = 22
_DBL_MIN = 2.2250738585072014e-308


class YamlLimitError(yaml.MarkedYAMLError):  # type: ignore[misc]
    """A YAML file beyond :func:`bounded_events`' limits (``problem`` says which)."""


def bounded_events(text: str) -> Iterator[yaml.Event]:
    """Yield the YAML events of ``text``, refusing what no parameter file needs.

    An alias, a node nested deeper than :data:`MAX_DEPTH` or the
    :data:`MAX_NODES` + 1st node is a :class:`YamlLimitError` at its mark,
    raised before anything is built from the events: an alias bomb is
    refused at its first alias, a deep nesting never reaches a recursion.

    Raises
    ------
    yaml.YAMLError
        Not YAML, or a :class:`YamlLimitError`.
    """
    depth = nodes = 0
    for event in yaml.parse(text, Loader=YAML_LOADER):
        if isinstance(event, yaml.AliasEvent):
            raise YamlLimitError(problem='aliases are not supported (as in rcl)',
                                 problem_mark=event.start_mark)
        if isinstance(event, yaml.CollectionEndEvent):
            depth -= 1
        elif isinstance(event, yaml.NodeEvent):
            nodes += 1
            if depth > MAX_DEPTH:
                raise YamlLimitError(problem=f'nested deeper than {MAX_DEPTH} levels',
                                     problem_mark=event.start_mark)
            if nodes > MAX_NODES:
                raise YamlLimitError(problem=f'more than {MAX_NODES} YAML nodes (a parameter '
                                     f'file has a few hundred)', problem_mark=event.start_mark)
            depth += isinstance(event, yaml.CollectionStartEvent)
        yield event


@dataclass(frozen=True, kw_only=True)
class Section:
    """One node's entry in a parameter file.

    Attributes
    ----------
    name : str
        The node name as written (``/**``, ``navprop``, ``/robot1/navprop``).
    parameters : dict[str, Value]
        Dotted parameter names to rcl-typed values, in file order.
    """

    name: str
    parameters: dict[str, Value]


def _strtol(text: str) -> int | None:
    """Return C ``strtol(text, &end, 0)`` when it reads all of ``text`` in int64, else None."""
    match = _INT.fullmatch(text.lstrip(_C_SPACE))
    if match is None:
        return None
    sign, digits = match.groups()
    if len(digits.lstrip('0xX')) > _INT64_DIGITS:
        return None  # ERANGE, and never a huge int() (Python refuses 4300 digits)
    if digits[:2] in ('0x', '0X'):
        value = int(digits[2:], 16)
    elif digits.startswith('0') and len(digits) > 1:
        value = int(digits[1:], 8)
    else:
        value = int(digits)
    value = -value if sign == '-' else value
    return value if _INT64[0] <= value <= _INT64[1] else None


def _finite_literal(body: str) -> tuple[float, bool] | None:
    """Return a decimal or hex float literal's value and whether its digits are non-zero."""
    hex_match = _HEX_FLOAT.fullmatch(body)
    if hex_match is not None:
        sign, digits = hex_match.groups()
        mantissa = re.split('[pP]', digits[2:])[0]
        value = float.fromhex(digits if re.search('[pP]', digits) else digits + 'p0')
        return (-value if sign == '-' else value), bool(re.search('[1-9a-fA-F]', mantissa))
    if _DECIMAL.fullmatch(body):
        mantissa = re.split('[eE]', body)[0]
        return float(body), bool(re.search('[1-9]', mantissa))
    return None


def _strtod(text: str) -> float | None:
    """Return C ``strtod`` when it reads all of ``text`` without a range error, else None."""
    body = text.lstrip(_C_SPACE)
    if _INF_NAN.fullmatch(body):
        value = math.nan if body.lstrip('+-').lower().startswith('nan') else math.inf
        return -value if body.startswith('-') else value
    parsed = _finite_literal(body)
    if parsed is None:
        return None
    value, nonzero = parsed
    if math.isinf(value) or (nonzero and abs(value) < _DBL_MIN):
        return None  # ERANGE: an overflow, or an underflow to zero or a subnormal
    return value


def rcl_scalar(text: str, *, quoted: bool) -> Scalar:
    """Type one scalar as rcl's ``get_value`` does.

    Parameters
    ----------
    text : str
        The scalar's text as YAML gives it.
    quoted : bool
        Whether it was single- or double-quoted (then it is a string).

    Returns
    -------
    bool, int, float or str
        The value rcl would hand the node.
    """
    if quoted:
        return text
    if text in _TRUE or text in _FALSE:
        return text in _TRUE
    integer = _strtol(text)
    if integer is not None:
        return integer
    special = _SPECIAL.get(text)
    if special is not None:
        return special
    double = _strtod(text)
    return text if double is None else double


@dataclass(frozen=True, kw_only=True)
class _Node:
    """A YAML node with its line: a scalar, a sequence or a mapping."""

    line: int
    scalar: Scalar | None = None
    items: tuple[_Node, ...] = ()
    pairs: tuple[tuple[str, _Node], ...] | None = None
    is_sequence: bool = False


class _Events:
    """PyYAML's events of one file, turned into :class:`_Node` trees."""

    def __init__(self, text: str, where: str) -> None:
        self._events: Iterator[yaml.Event] = bounded_events(text)
        self._where = where

    def error(self, line: int, message: str) -> ConfigError:
        """Return the error naming the file and line."""
        return ConfigError(f'{self._where}:{line}: {message}')

    def next(self) -> yaml.Event:
        """Return the next event; a YAML syntax error becomes a ConfigError."""
        try:
            return next(self._events)
        except yaml.YAMLError as exc:
            mark = getattr(exc, 'problem_mark', None)
            line = mark.line + 1 if mark is not None else 0
            problem = getattr(exc, 'problem', None) or exc
            raise self.error(line, str(problem) if isinstance(exc, YamlLimitError) else
                             f'not YAML: {problem}') from None

    def documents(self) -> list[_Node]:
        """Return the root node of each document."""
        roots: list[_Node] = []
        event = self.next()
        while not isinstance(event, yaml.StreamEndEvent):
            if isinstance(event, yaml.DocumentStartEvent):
                roots.append(self.node(self.next(), depth=0))
            event = self.next()
        return roots

    def node(self, event: yaml.Event, *, depth: int) -> _Node:
        """Return the node that starts with ``event`` (no alias: :func:`bounded_events`)."""
        line = event.start_mark.line + 1
        if isinstance(event, yaml.ScalarEvent):
            return _Node(line=line, scalar=self.scalar(event))
        if isinstance(event, yaml.SequenceStartEvent):
            return self.sequence(line, depth)
        if isinstance(event, yaml.MappingStartEvent):
            return self.mapping(line, depth)
        raise self.error(line, f'unexpected {type(event).__name__}')

    def scalar(self, event: yaml.ScalarEvent) -> Scalar:
        """Type a scalar event; an empty unquoted one is an error (rcl: 'No value')."""
        quoted = event.style in ("'", '"')
        if not quoted and event.value == '':
            raise self.error(event.start_mark.line + 1, 'no value')
        return rcl_scalar(event.value, quoted=quoted)

    def sequence(self, line: int, depth: int) -> _Node:
        """Read a sequence's items up to its end."""
        items: list[_Node] = []
        event = self.next()
        while not isinstance(event, yaml.SequenceEndEvent):
            items.append(self.node(event, depth=depth + 1))
            event = self.next()
        return _Node(line=line, items=tuple(items), is_sequence=True)

    def mapping(self, line: int, depth: int) -> _Node:
        """Read a mapping's pairs up to its end; keys are plain text, each once."""
        pairs: list[tuple[str, _Node]] = []
        keys: set[str] = set()
        event = self.next()
        while not isinstance(event, yaml.MappingEndEvent):
            key_line = event.start_mark.line + 1
            if not isinstance(event, yaml.ScalarEvent) or event.value == '':
                raise self.error(key_line, 'a key must be a non-empty name')
            if event.value in keys:
                raise self.error(key_line, f'duplicate key {event.value!r}')
            keys.add(event.value)
            pairs.append((event.value, self.node(self.next(), depth=depth + 1)))
            event = self.next()
        return _Node(line=line, pairs=tuple(pairs))


def _array(node: _Node, name: str, events: _Events) -> Value:
    """Return a sequence's values: scalars of one rcl type."""
    if not node.items:
        raise events.error(node.line, f'{name}: an empty sequence has no type')
    values = []
    for item in node.items:
        if item.scalar is None:
            raise events.error(item.line, f'{name}: a sequence holds scalars only')
        values.append(item.scalar)
    kinds = {type(v) for v in values}
    if len(kinds) != 1:
        raise events.error(node.line, f'{name}: a sequence holds values of one type, got '
                           + ', '.join(sorted(k.__name__ for k in kinds))
                           + " (write 50.0, not 50, beside doubles)")
    return values  # type: ignore[return-value]


def _parameters(node: _Node, prefix: str, out: dict[str, Value], events: _Events) -> None:
    """Flatten the mapping under ``ros__parameters`` into dotted names."""
    if node.pairs is None:
        raise events.error(node.line, f'{prefix or PARAMS_KEY}: expected a mapping')
    for key, child in node.pairs:
        name = f'{prefix}.{key}' if prefix else key
        if child.pairs is not None:
            _parameters(child, name, out, events)
            continue
        if name in out:
            raise events.error(child.line, f'parameter {name!r} given twice')
        value = _array(child, name, events) if child.is_sequence else child.scalar
        assert value is not None  # a child without pairs is a scalar or a sequence
        out[name] = value


def _sections(node: _Node, names: tuple[str, ...], out: list[Section],
              events: _Events) -> None:
    """Walk the node-name levels down to each ``ros__parameters``."""
    if node.pairs is None:
        where = '/'.join(names) or 'the file'
        raise events.error(node.line, f'{where}: expected node names, then {PARAMS_KEY}')
    for key, child in node.pairs:
        if key != PARAMS_KEY:
            _sections(child, (*names, key), out, events)
            continue
        if not names:
            raise events.error(child.line, f'no node name before {PARAMS_KEY}')
        parameters: dict[str, Value] = {}
        _parameters(child, '', parameters, events)
        out.append(Section(name='/'.join(names), parameters=parameters))


def parse_rcl_yaml(text: str, *, where: str = '<string>') -> list[Section]:
    """Parse parameter-file text; return its sections in file order.

    Parameters
    ----------
    text : str
        The file's text.
    where : str
        What to name in errors (the path).

    Returns
    -------
    list of Section
        One per node name, in the order first seen; later sections of the same
        name are merged into it.

    Raises
    ------
    ConfigError
        ``"<where>:<line>: ..."`` for anything rcl (or this reader, where
        stricter) refuses.
    """
    events = _Events(text, where)
    roots = events.documents()
    if len(roots) > 1:
        raise events.error(roots[1].line, 'more than one YAML document')
    found: list[Section] = []
    if roots and not (roots[0].scalar is not None and roots[0].scalar == 'null'):
        _sections(roots[0], (), found, events)
    merged: dict[str, dict[str, Value]] = {}
    for section in found:
        merged.setdefault(section.name, {}).update(section.parameters)
    return [Section(name=name, parameters=values) for name, values in merged.items()]


def read_yaml_text(path: Path, *, what: str = 'parameters', max_bytes: int = MAX_BYTES) -> str:
    """Return a YAML file's text: UTF-8, at most ``max_bytes``, never read further.

    Every YAML file the package reads (parameters, scenarios) is read so.

    Raises
    ------
    ConfigError
        ``"<path>: cannot read <what>: ..."``, ``"<path>: larger than N
        bytes; not a <what> file"`` or ``"<path>: not UTF-8 text (byte N)"``.
    """
    try:
        with Path(path).open('rb') as stream:
            raw = stream.read(max_bytes + 1)
    except OSError as exc:
        raise ConfigError(f'{path}: cannot read {what}: {exc.strerror or exc}') from None
    if len(raw) > max_bytes:
        kind = 'parameter' if what == 'parameters' else what.removeprefix('the ')
        raise ConfigError(f'{path}: larger than {max_bytes} bytes; not a {kind} file')
    try:
        return raw.decode('utf-8')
    except UnicodeDecodeError as exc:
        raise ConfigError(f'{path}: not UTF-8 text (byte {exc.start})') from None


def read_rcl_yaml(path: Path, *, max_bytes: int = MAX_BYTES) -> list[Section]:
    """Read a parameter file (:func:`read_yaml_text`) as rcl reads it.

    Raises
    ------
    ConfigError
        The file is missing, too large, not UTF-8, or refused by
        :func:`parse_rcl_yaml`; the message starts with the path.
    """
    text = read_yaml_text(path, max_bytes=max_bytes)
    return parse_rcl_yaml(text, where=str(path))


def _pattern(name: str) -> re.Pattern[str]:
    """Return the regular expression of a section name (``/*`` one component, ``/**`` any)."""
    absolute = name if name.startswith('/') else '/' + name
    parts = re.split(r'(/\*\*|/\*)', absolute)
    regex = ''.join({'/**': r'(/\w+)*', '/*': r'(/\w+)'}.get(p, re.escape(p)) for p in parts)
    return re.compile(regex)


def matches_node(section_name: str, node_fqn: str) -> bool:
    """Whether a section applies to the node of fully qualified name ``node_fqn``.

    Examples
    --------
    >>> matches_node('/**', '/robot1/navprop'), matches_node('navprop', '/navprop')
    (True, True)
    >>> matches_node('/robot1/navprop', '/navprop'), matches_node('/*/navprop', '/r1/navprop')
    (False, True)
    """
    return _pattern(section_name).fullmatch(node_fqn) is not None


def node_parameters(sections: list[Section], node_fqn: str) -> dict[str, Value]:
    """Return the parameters that apply to ``node_fqn``: matching sections in file order."""
    values: dict[str, Value] = {}
    for section in sections:
        if matches_node(section.name, node_fqn):
            values.update(section.parameters)
    return values
