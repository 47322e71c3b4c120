"""
The run's configuration inside a bag, so that a bag alone can be analyzed and re-simulated.

The recorder writes three kinds of MCAP Metadata records (repeated in every split file):

* :data:`PARAMS_FILE_RECORD` ``{'path', 'text'}``: the parameters file the run was started with;
* :data:`NODE_PARAMETERS_RECORD` ``{'node', 'parameters'}``, one per node of the namespace: every
  parameter the node had when the recorder first saw it, as parameters-file YAML
  (``{<node>: {ros__parameters: {...}}}``);
* :data:`CONFIG_RECORD` ``{'params_yaml', 'sources'}``: the effective configuration as a
  parameters file that :func:`~friction_drive_axis.core.config.params_file.parse_params` loads: the
  params file, overridden by the live parameters of the package's nodes. It is rewritten each
  time the parameters of another node arrive; the last one wins.

Everything is YAML text; floats round-trip exactly (PyYAML writes ``repr``).
"""

import copy
from typing import Any, Dict, List, Mapping, Optional, Sequence, Tuple

from friction_drive_axis.core.config.axis import AxisConfig
from friction_drive_axis.core.config.params_file import (load_params_tree, NODE_SECTIONS,
                                                         parse_params, SHARED_KEY,
                                                         SHARED_PARAMETER_NAMES, to_params_tree)
from friction_drive_axis.core.config.schema import leaves
from friction_drive_axis.errors import ConfigurationError
import yaml

PARAMS_FILE_RECORD = 'friction_drive_axis/params_file'
NODE_PARAMETERS_RECORD = 'friction_drive_axis/node_parameters'
CONFIG_RECORD = 'friction_drive_axis/config'

#: whose copy of the shared parameters wins when nodes disagree (the plant's owner first)
SHARED_PRECEDENCE = ('axis_driver', 'axis_controller', 'step_sequencer', 'mcap_recorder')


def params_file_record(path: str, text: str) -> Dict[str, str]:
    """Return the record of the parameters file ``path`` whose content is ``text``."""
    return {'path': str(path), 'text': text}


def node_parameters_record(node: str, parameters: Mapping[str, Any]) -> Dict[str, str]:
    """Return the record of one node's parameters (``node`` fully qualified)."""
    values = {k: list(v) if isinstance(v, tuple) else v for k, v in sorted(parameters.items())}
    text = yaml.safe_dump({node: {'ros__parameters': values}}, sort_keys=False)
    return {'node': node, 'parameters': text}


def read_node_parameters(record: Mapping[str, str]) -> Tuple[str, Dict[str, Any]]:
    """Return ``(node, {name: value})`` of a :func:`node_parameters_record`."""
    tree = yaml.safe_load(record['parameters']) or {}
    node = record.get('node') or next(iter(tree), '')
    return node, dict((tree.get(node) or {}).get('ros__parameters') or {})


def load_params_text(text: str) -> AxisConfig:
    """Parse parameters-file text exactly as a file on disk is parsed."""
    return parse_params(load_params_tree(text))


def _drop(tree: Dict[str, Any], field: str) -> bool:
    """Remove the parameter ``<section>.<name>`` from a parameters tree; False if absent."""
    section, _, name = field.partition('.')
    keys = [k for k in tree if _section_of(str(k)) == section]
    for key in keys:
        params = (tree[key] or {}).get('ros__parameters') or {}
        if name in params:
            del params[name]
            return True
        node, parts = params, name.split('.')
        for part in parts[:-1]:
            node = node.get(part) if isinstance(node, dict) else None
        if isinstance(node, dict) and parts[-1] in node:
            del node[parts[-1]]
            return True
    return False


def _section_of(key: str) -> Optional[str]:
    if key == SHARED_KEY:
        return 'shared'
    return NODE_SECTIONS.get(key.rstrip('/').rsplit('/', 1)[-1])


def lenient_config(tree: Mapping[str, Any]) -> Tuple[AxisConfig, List[str]]:
    """
    Parse a parameters tree, leaving out the parameters this version does not accept.

    A bag recorded by another version of the package may hold a key that was renamed or a
    value whose type changed; the rest of its configuration is still the run's.

    :returns: the configuration and the ``'name (reason)'`` of every parameter left out.
    :raises ConfigurationError: for an error that is not one parameter's (a cross-field rule).
    """
    work = copy.deepcopy(dict(tree))
    dropped: List[str] = []
    while True:
        try:
            return parse_params(work), dropped
        except ConfigurationError as err:
            if not _drop(work, err.field):
                raise
            dropped.append(f'{err.field} ({err.allowed})')


def effective_params_tree(params_text: Optional[str],
                          nodes: Sequence[Tuple[str, Mapping[str, Any]]], strict: bool = True
                          ) -> Tuple[Dict[str, Any], List[str]]:
    """
    Build the effective configuration as a parameters-file mapping.

    :param params_text: the parameters file the run started with (None: defaults).
    :param nodes: ``(fully qualified node, parameters)`` of the nodes seen; a node whose base
        name is one of the package's contributes its own section, and the shared section comes
        from the first of :data:`SHARED_PRECEDENCE` present. Parameters outside the schema
        (``use_sim_time``, QoS overrides...) are left out.
    :param strict: refuse any invalid value (else leave such values out, as
        :func:`lenient_config` does).
    :returns: the mapping and a list naming the sources used.
    :raises ConfigurationError: when the parameters file or a value is invalid.
    """
    dropped: List[str] = []
    if not params_text:
        base = AxisConfig()
    elif strict:
        base = load_params_text(params_text)
    else:
        base, dropped = lenient_config(load_params_tree(params_text))
    sources = ['params file' if params_text else 'defaults']
    if dropped:
        sources[0] += ' (left out: ' + '; '.join(dropped) + ')'
    by_name: Dict[str, Mapping[str, Any]] = {}
    for fqn, params in nodes:
        base_name = fqn.rstrip('/').rsplit('/', 1)[-1]
        if base_name in NODE_SECTIONS and base_name != 'design_report':
            by_name.setdefault(base_name, params)
    tree: Dict[str, Any] = {}
    shared_from = next((n for n in SHARED_PRECEDENCE if n in by_name), None)
    if shared_from is not None:
        shared = {k: _plain(v) for k, v in by_name[shared_from].items()
                  if k in SHARED_PARAMETER_NAMES}
        tree[SHARED_KEY] = {'ros__parameters': shared}
    for name, params in by_name.items():
        section = NODE_SECTIONS[name]
        known = {leaf.name for leaf in leaves(type(getattr(base, section)))}
        own = {k: _plain(v) for k, v in params.items() if k in known}
        tree[f'/**/{name}'] = {'ros__parameters': own}
        sources.append(f'parameters of {name}')
    if strict:
        parse_params(tree, base)  # validate now: a bad record fails at the recorder, not later
    merged = _merge(to_params_tree(base), tree)
    return merged, sources


def _plain(value: Any) -> Any:
    if isinstance(value, (tuple, list)) or type(value).__name__ == 'array':
        return [_plain(v) for v in value]
    return value


def _merge(base: Dict[str, Any], over: Mapping[str, Any]) -> Dict[str, Any]:
    out = {k: {'ros__parameters': dict(v['ros__parameters'])} for k, v in base.items()}
    for key, body in over.items():
        out.setdefault(key, {'ros__parameters': {}})['ros__parameters'].update(
            body['ros__parameters'])
    return out


def config_record(tree: Mapping[str, Any], sources: Sequence[str]) -> Dict[str, str]:
    """Return the record holding the effective configuration."""
    return {'params_yaml': yaml.safe_dump(dict(tree), sort_keys=False),
            'sources': ', '.join(sources)}


def config_from_records(records: Sequence[Tuple[str, Mapping[str, str]]]
                        ) -> Tuple[Optional[AxisConfig], str]:
    """
    Return the run's configuration from a bag's Metadata records, and where it came from.

    The last :data:`CONFIG_RECORD` wins; without one, the configuration is rebuilt from the
    params-file and node-parameter records; without any, ``(None, reason)``. Parameters this
    version does not accept are left out (:func:`lenient_config`) and named in the source.
    """
    configs = [data for name, data in records if name == CONFIG_RECORD]
    try:
        if configs:
            tree = load_params_tree(configs[-1]['params_yaml'])
            source = configs[-1].get('sources', 'config record')
        else:
            files = [data for name, data in records if name == PARAMS_FILE_RECORD]
            nodes = [read_node_parameters(data) for name, data in records
                     if name == NODE_PARAMETERS_RECORD]
            if not files and not nodes:
                return None, 'the bag holds no configuration record'
            tree, sources = effective_params_tree(files[-1]['text'] if files else None, nodes,
                                                  strict=False)
            source = ', '.join(sources)
        config, dropped = lenient_config(tree)
        if dropped:
            source += '; left out: ' + '; '.join(dropped)
        return config, source
    except (ConfigurationError, yaml.YAMLError, KeyError) as err:
        return None, f'the configuration stored in the bag is invalid: {err}'
