"""
Configuration files: one YAML format for in-process runs and for the nodes.

A config file is a ROS 2 parameter file, so the same file works with
``--ros-args --params-file FILE`` and with ``raed run --config FILE``::

    /**:
      ros__parameters:
        scenario: air_hockey
        aurora:
          iterations: 100

Nested keys are ROS parameter namespaces: ``aurora.iterations`` above. Every
section maps onto a dataclass of defaults (``cell``, ``model``, ``training``,
``aurora``...), built with :func:`build_dataclass`, which rejects unknown keys
and values of the wrong type with a message naming the key.
"""

import dataclasses
import pathlib
import re
import typing

import yaml

WILDCARD_NODE = '/**'
# PyYAML reads YAML 1.1, where a float needs a dot in its mantissa: ``2e-4`` is a
# string there but a number in YAML 1.2 and in ROS 2's parameter parser, so a float
# field accepts it (``--set aurora.l_alpha=2e-4`` and config files alike).
_EXPONENT_FLOAT = re.compile(r'[-+]?(\d+\.?\d*|\.\d+)[eE][-+]?\d+')


def parse_overrides(pairs):
    """Turn ``--set`` pairs ``['aurora.iterations=20', ...]`` into a dict of YAML scalars."""
    overrides = {}
    for pair in pairs or ():
        key, sep, value = pair.partition('=')
        if not sep or not key.strip():
            raise ValueError(f'--set {pair!r}: expected KEY=VALUE')
        overrides[key.strip()] = yaml.safe_load(value)
    return overrides


def flatten(tree, prefix=''):
    """Turn nested dicts into ``{'a.b.c': value}``, the ROS parameter naming."""
    flat = {}
    for key, value in tree.items():
        name = f'{prefix}{key}'
        if isinstance(value, dict):
            flat.update(flatten(value, name + '.'))
        else:
            flat[name] = value
    return flat


def load_parameters(path, node_name=None):
    """
    Read a ROS 2 parameter file and return its parameters, flattened.

    Parameters under ``/**`` apply to every node; those under ``node_name`` (when
    given) override them, as ``--params-file`` does.
    """
    path = pathlib.Path(path)
    try:
        document = yaml.safe_load(path.read_text()) or {}
    except yaml.YAMLError as error:
        raise ValueError(f'config {path}: not valid YAML: {error}') from error
    if not isinstance(document, dict):
        raise ValueError(f'config {path}: expected a mapping of node names')
    flat = {}
    for node in (WILDCARD_NODE, node_name):
        if node is None or node not in document:
            continue
        section = document[node]
        if not isinstance(section, dict) or 'ros__parameters' not in section:
            raise ValueError(f'config {path}: node {node!r} has no ros__parameters')
        flat.update(flatten(section['ros__parameters'] or {}))
    return flat


def parameter_file(flat):
    """Return flat parameters as a ROS 2 parameter file for every node (``/**``)."""
    tree = {}
    for key, value in flat.items():
        *heads, leaf = key.split('.')
        node = tree
        for head in heads:
            node = node.setdefault(head, {})
        node[leaf] = value
    return yaml.safe_dump({WILDCARD_NODE: {'ros__parameters': tree}}, sort_keys=False)


def section(flat, prefix):
    """Return the keys of ``flat`` under ``prefix.``, with the prefix removed."""
    dotted = prefix + '.'
    return {key[len(dotted):]: value for key, value in flat.items() if key.startswith(dotted)}


def _coerce(name, value, annotation):
    origin = typing.get_origin(annotation)
    if origin is typing.Union:  # Optional[X]
        options = [a for a in typing.get_args(annotation) if a is not type(None)]
        if value is None:
            return None
        return _coerce(name, value, options[0])
    if annotation is float and isinstance(value, (int, float)) and not isinstance(value, bool):
        return float(value)
    if annotation is float and isinstance(value, str) and _EXPONENT_FLOAT.fullmatch(value):
        return float(value)
    if annotation is int and isinstance(value, int) and not isinstance(value, bool):
        return value
    if annotation is bool and isinstance(value, bool):
        return value
    if annotation is str and isinstance(value, str):
        return value
    if origin in (tuple, list) and isinstance(value, (list, tuple)):
        args = typing.get_args(annotation)
        item = args[0] if args else typing.Any
        if item is typing.Any:
            return tuple(value) if origin is tuple else list(value)
        items = [_coerce(f'{name}[{i}]', v, item) for i, v in enumerate(value)]
        return tuple(items) if origin is tuple else items
    if annotation is typing.Any:
        return value
    raise ValueError(f'{name}: expected {getattr(annotation, "__name__", annotation)}, '
                     f'got {value!r}')


def build_dataclass(cls, values, prefix=''):
    """
    Build dataclass ``cls`` from defaults overridden by ``values``.

    Unknown keys and values of the wrong type raise ``ValueError`` naming the
    key, so a typo in a YAML file is an error rather than a silent default.
    """
    hints = typing.get_type_hints(cls)
    fields = {f.name for f in dataclasses.fields(cls) if f.init}
    unknown = sorted(set(values) - fields)
    if unknown:
        raise ValueError(f'unknown parameter(s) {", ".join(prefix + k for k in unknown)}; '
                         f'known: {", ".join(sorted(fields))}')
    kwargs = {key: _coerce(prefix + key, value, hints[key]) for key, value in values.items()}
    return cls(**kwargs)


def to_parameters(instance, prefix=''):
    """Flatten a dataclass to ``{'prefix.field': value}`` (tuples become lists)."""
    flat = {}
    for field in dataclasses.fields(instance):
        value = getattr(instance, field.name)
        if dataclasses.is_dataclass(value):
            flat.update(to_parameters(value, f'{prefix}{field.name}.'))
        else:
            flat[prefix + field.name] = list(value) if isinstance(value, tuple) else value
    return flat
