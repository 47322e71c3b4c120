"""
Read and write ROS 2 parameters files as :class:`AxisConfig`.

The same YAML file drives ``simulate`` and the nodes::

    /**:                     # shared by every node
      ros__parameters:
        rate_hz: 2000.0
    /**/axis_controller:     # one section per node, matched on the node's base name
      ros__parameters:
        imc:
          cutoff_hz: 300.0

Nested mappings flatten to dotted ROS parameter names (``imc.cutoff_hz``), as rcl does.
"""

from pathlib import Path
import re
from typing import Any, Dict, IO, Mapping, Sequence, Union

from friction_drive_axis.core.config.axis import AxisConfig
from friction_drive_axis.core.config.schema import flatten_mapping, from_flat, leaves, to_flat
from friction_drive_axis.core.config.shared import SharedConfig
from friction_drive_axis.errors import ConfigurationError
import yaml

#: node name -> AxisConfig section holding its own parameters
NODE_SECTIONS = {
    'axis_driver': 'driver',
    'axis_controller': 'controller',
    'step_sequencer': 'sequencer',
    'mcap_recorder': 'recorder',
    'axis_container': 'container',  # driver, controller and sequencer in one process
    'design_report': 'design',  # not a node: read by design_report, ignored by ROS
}
SHARED_KEY = '/**'


class _Loader(yaml.SafeLoader):
    """YAML loader that reads ``1e-9`` as a float, as rcl's parameter parser does."""


_Loader.add_implicit_resolver(
    'tag:yaml.org,2002:float',
    re.compile(r'^[-+]?(?:[0-9][0-9_]*)(?:\.[0-9_]*)?[eE][-+]?[0-9]+$'),
    list('-+0123456789'))


def _section_name(key: str) -> str:
    if key == SHARED_KEY:
        return 'shared'
    node = key.rstrip('/').rsplit('/', 1)[-1]
    if node not in NODE_SECTIONS:
        raise ConfigurationError(key, '...', 'a node of this package: "/**" or one of '
                                 + ', '.join(f'"/**/{n}"' for n in NODE_SECTIONS))
    return NODE_SECTIONS[node]


def parse_params(tree: Mapping[str, Any], base: AxisConfig = AxisConfig()) -> AxisConfig:
    """
    Turn a parsed parameters file into a validated :class:`AxisConfig`.

    :param tree: the YAML document (``{node_key: {'ros__parameters': {...}}}``).
    :param base: values the file does not set.
    :raises ConfigurationError: unknown node or key, wrong type, value out of range, or a
        cross-field rule broken; the message names the field.
    """
    if not isinstance(tree, Mapping):
        raise ConfigurationError('<file>', type(tree).__name__, 'a mapping of node sections')
    flat: Dict[str, Any] = {}
    for key, body in tree.items():
        name = _section_name(str(key))
        if not isinstance(body, Mapping) or set(body) != {'ros__parameters'}:
            raise ConfigurationError(str(key), '...', 'a single "ros__parameters" mapping')
        params = body['ros__parameters'] or {}
        for pname, value in flatten_mapping(params).items():
            flat[f'{name}.{pname}'] = value
    return from_flat(AxisConfig, flat, base=base)


def load_params_tree(text: Union[str, IO[str]]) -> Dict[str, Any]:
    """Parse parameters-file text (or a stream) into its mapping, reading numbers as rcl does."""
    tree = yaml.load(text, Loader=_Loader) or {}
    if not isinstance(tree, dict):
        raise ConfigurationError('<file>', type(tree).__name__, 'a mapping of node sections')
    return tree


def load_params_file(path: Union[str, Path]) -> AxisConfig:
    """Load a ROS 2 parameters file; see :func:`parse_params`."""
    with open(path, encoding='utf-8') as stream:
        return parse_params(load_params_tree(stream))


def load_params_files(paths: Sequence[Union[str, Path]]) -> AxisConfig:
    """
    Load several parameters files in order, later files overriding earlier ones.

    As rcl does with several ``--params-file``: e.g. the shipped file, then a ``tune`` overlay.
    """
    config = AxisConfig()
    for path in paths:
        with open(path, encoding='utf-8') as stream:
            config = parse_params(load_params_tree(stream), base=config)
    return config


def node_parameters(config: AxisConfig, node: str) -> Dict[str, Any]:
    """Return the flat ROS parameters of one node: the shared ones plus its own section."""
    flat = to_flat(config.shared)
    flat.update(to_flat(getattr(config, NODE_SECTIONS[node])))
    return flat


def to_params_tree(config: AxisConfig) -> Dict[str, Any]:
    """Render a config as a parameters-file mapping (flat dotted keys, which rcl accepts)."""
    tree: Dict[str, Any] = {SHARED_KEY: {'ros__parameters': to_flat(config.shared)}}
    for node, attr in NODE_SECTIONS.items():
        tree[f'/**/{node}'] = {'ros__parameters': to_flat(getattr(config, attr))}
    return tree


def dump_params_file(config: AxisConfig, path: Union[str, Path]) -> None:
    """Write a config as a ROS 2 parameters file that :func:`load_params_file` reads back."""
    with open(path, 'w', encoding='utf-8') as stream:
        yaml.safe_dump(to_params_tree(config), stream, sort_keys=False)


def with_overrides(config: AxisConfig, overrides: Mapping[str, Any]) -> AxisConfig:
    """Return ``config`` with dotted overrides such as ``{'shared.rate_hz': 5000.0}``."""
    return from_flat(AxisConfig, dict(overrides), base=config)


SHARED_PARAMETER_NAMES = tuple(leaf.name for leaf in leaves(SharedConfig))
