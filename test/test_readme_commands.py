"""
The documented ``ros2 param set`` / ``ros2 service call`` lines, as a ROS user's shell passes them.

Every such line of the command blocks of the README and of ``doc/*.md`` is parsed with ``shlex``
(the shell's quoting) and its value read as ``ros2 param set`` reads it: with YAML
(``yaml.safe_load``; ``2.0e5`` is a string there, ``1`` an integer). Against the four nodes running
on the simulated axis: each parameter is declared by its node with the type the value has and
(unless the line says it is refused) within the descriptor's range; each service exists with the
type the line names and its request fields. The lines of the manual path (the block with
``step_forward``) are then set in the README's order: accepted, or refused where the line's comment
says so.
"""

import importlib
from pathlib import Path
import re
import shlex
from typing import Any, Dict, List, NamedTuple, Optional

import node_helpers as nh
import pytest
from rcl_interfaces.msg import ParameterType
from rcl_interfaces.srv import DescribeParameters
from rclpy.parameter import Parameter
from ros_harness import RosGraph
import yaml

pytestmark = [pytest.mark.ros, pytest.mark.slow]

ROOT = Path(__file__).resolve().parent.parent
#: the user documentation: the README, then its reference pages
DOCUMENTS = [ROOT / 'README.md'] + sorted((ROOT / 'doc').glob('*.md'))
NODES = ('driver', 'controller', 'step_sequencer', 'recorder')
_TYPES = {ParameterType.PARAMETER_BOOL: bool, ParameterType.PARAMETER_INTEGER: int,
          ParameterType.PARAMETER_DOUBLE: float, ParameterType.PARAMETER_STRING: str}


class Command(NamedTuple):
    """One documented line: a ``ros2 param set`` or a ``ros2 service call``."""

    kind: str            # 'param' or 'service'
    target: str          # node (param) or service name
    name: str            # parameter name or service type
    value: Any           # the parameter value as ros2 param reads it, or the request dict
    refused: bool        # the line's comment says it is refused
    block: str           # its document and the index of its command block there
    line: str


def get_service(srv_type: str) -> Any:
    """Return the service class of ``pkg/srv/Name``."""
    package, kind, name = srv_type.split('/')
    return getattr(importlib.import_module(f'{package}.{kind}'), name)


def ros2_param_value(text: str) -> Any:
    """
    Return the value ``ros2 param set`` sets for its argument ``text``.

    As ros2param does: YAML reads it; a bool, int, float or list of one of them keeps that
    type, anything else (a string, null, a mapping) is the text itself, a string.
    """
    value = yaml.safe_load(text)
    if isinstance(value, (bool, int, float)):
        return value
    if isinstance(value, list) and value and all(isinstance(v, type(value[0])) for v in value):
        return value
    return text


def readme_commands() -> List[Command]:
    """Return every ``ros2 param set`` / ``ros2 service call`` line of the documents' blocks."""
    out = []
    blocks = [(f'{path.name}#{index}', block) for path in DOCUMENTS
              for index, block in enumerate(re.findall(r'```bash\n(.*?)```',
                                                       path.read_text(encoding='utf-8'), re.S))]
    for index, block in blocks:
        for line in block.splitlines():
            if not line.startswith(('ros2 param set ', 'ros2 service call ')):
                continue
            words = shlex.split(line, comments=True)  # as the shell passes them
            comment = re.search(r'\s#\s*(.*)$', line)
            refused = bool(comment) and comment.group(1).startswith('refused')
            if words[1] == 'param':
                [node, name, text] = words[3:]
                value = ros2_param_value(text)
                out.append(Command('param', node, name, value, refused, index, line))
            else:
                service, srv_type, *request = words[3:]
                value = yaml.safe_load(request[0]) if request else {}
                out.append(Command('service', service, srv_type, value or {}, refused, index,
                                   line))
    return out


def describe(client, node: str, names: List[str]) -> Dict[str, Any]:
    """Return the descriptors of a node's parameters by name (its describe_parameters)."""
    reply = client.call_service(DescribeParameters, f'{node}/describe_parameters',
                                DescribeParameters.Request(names=names))
    return dict(zip(names, reply.descriptors))


def in_range(descriptor, value) -> Optional[bool]:
    """Tell whether ``value`` is inside the descriptor's range (None: it has none)."""
    for ranges in (descriptor.floating_point_range, descriptor.integer_range):
        if ranges:
            return ranges[0].from_value <= value <= ranges[0].to_value
    return None


@pytest.fixture(scope='module')
def axis(tmp_path_factory):
    """Run the four nodes in lockstep on the simulated plant; yield a client of them."""
    work = tmp_path_factory.mktemp('readme')
    config = nh.axis_config({'recorder.output_dir': str(work / 'runs')})
    params = nh.write_config(config, work / 'axis.yaml')
    with RosGraph(work) as graph:
        for name in NODES:
            graph.spawn(name, params, namespace=nh.NS)
        yield graph.client('readme')


def test_the_readme_names_commands_of_every_kind():
    commands = readme_commands()
    assert len([c for c in commands if c.kind == 'param']) >= 6
    assert len([c for c in commands if c.kind == 'service']) >= 8
    assert any(c.refused for c in commands)


def test_readme_parameters_exist_with_the_type_yaml_gives_and_in_range(axis):
    # (each line's value as YAML reads it: the declared type, inside the range)
    commands = [c for c in readme_commands() if c.kind == 'param']
    for node in sorted({c.target for c in commands}):
        ours = [c for c in commands if c.target == node]
        found = describe(axis, node, [c.name for c in ours])
        for c in ours:
            d = found[c.name]
            declared = _TYPES.get(d.type)
            assert declared is not None, f'{c.line}: {c.name} is not declared by {node}'
            assert type(c.value) is declared, (
                f'{c.line}: YAML reads {c.value!r} as {type(c.value).__name__}, {c.name} is '
                f'{declared.__name__}')
            if not c.refused and declared in (int, float):
                assert in_range(d, c.value) is not False, f'{c.line}: outside the range'


def test_readme_services_exist_with_their_types_and_request_fields(axis):
    commands = [c for c in readme_commands() if c.kind == 'service']
    for c in commands:
        axis.wait_for_service(get_service(c.name), c.target, timeout_s=30.0)
    served = dict(axis.node.get_service_names_and_types())
    for c in commands:
        assert c.name in served[c.target], (c.line, served[c.target])
        fields = get_service(c.name).Request.get_fields_and_field_types()
        assert set(c.value) <= set(fields), (c.line, fields)


def test_the_manual_path_parameter_lines_are_accepted_or_refused_as_the_readme_says(axis):
    commands = readme_commands()
    [block] = {c.block for c in commands if c.target.endswith('/step_forward')}
    for c in [c for c in commands if c.kind == 'param' and c.block == block]:
        [result] = axis.set_parameters(c.target, {c.name: c.value})
        assert result.successful != c.refused, (c.line, result.reason)


def test_a_float_parameter_given_an_integer_or_a_yaml_string_says_what_to_write(axis):
    node = f'{nh.NS}/step_sequencer'
    [result] = axis.set_parameters(node, {'target_m': yaml.safe_load('1')})
    assert not result.successful and 'write 1.0' in result.reason, result.reason
    [result] = axis.set_parameters(f'{nh.NS}/axis_controller',
                                   {'pid.kp_n_per_m': yaml.safe_load('2.0e5')})
    assert not result.successful and 'write 2.0e+5' in result.reason, result.reason
    # the value is untouched by a refusal, and the float as written is accepted
    assert axis.set_parameters(node, {'target_m': 0.0})[0].successful
    assert Parameter('x', value=yaml.safe_load('2.0e+5')).type_ == Parameter.Type.DOUBLE
