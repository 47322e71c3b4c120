"""
What the shipped Foxglove and PlotJuggler layouts (config/) plot: topics, fields and names.

Both layouts plot JointState records: Foxglove by index (``/axis/controller_state.position[3]``,
its ``label`` the name at that index), PlotJuggler by name (``/axis/controller_state/error_m/
position``, its JointState parser's series names). :func:`layout_refs` reads both files into
one list; :func:`check_against_bag` checks every reference against a recording.
"""

import json
from pathlib import Path
import re
from typing import Dict, List, NamedTuple, Optional
import xml.etree.ElementTree as ET

from friction_drive_axis.bag.reader import BagReader

CONFIG = Path(__file__).resolve().parent.parent / 'config'
FOXGLOVE = CONFIG / 'foxglove_layout.json'
PLOTJUGGLER = CONFIG / 'plotjuggler_layout.xml'
#: the namespace the layouts are written for (the default)
NAMESPACE = '/axis'
#: the self-describing JointState records (names = fields; a Foxglove label is the name)
NAMED_RECORDS = ('/controller_state', '/step_results')
_FOXGLOVE_PATH = re.compile(r'^(?P<topic>/[^.]+)\.(?P<field>position|velocity|effort)'
                            r'\[(?P<index>\d+)\]$')
_PLOTJUGGLER_CURVE = re.compile(r'^(?P<topic>/.+)/(?P<name>[^/]+)/'
                                r'(?P<field>position|velocity|effort)$')


class Ref(NamedTuple):
    """One plotted series: a JointState field, by index (Foxglove) or by name (PlotJuggler)."""

    source: str
    topic: str
    field: str
    index: Optional[int]
    name: str


def foxglove_panels() -> Dict[str, dict]:
    """Return the Foxglove layout's panels (id -> config), checking the layout tree uses each."""
    doc = json.loads(FOXGLOVE.read_text(encoding='utf-8'))
    leaves: List[str] = []

    def walk(node) -> None:
        if isinstance(node, str):
            leaves.append(node)
        else:
            assert set(node) >= {'first', 'second', 'direction'}, node
            walk(node['first'])
            walk(node['second'])
    walk(doc['layout'])
    assert sorted(leaves) == sorted(doc['configById']), (leaves, list(doc['configById']))
    return doc['configById']


def foxglove_topics() -> List[str]:
    """Return the topics the Foxglove panels other than plots show."""
    return [config[key] for config in foxglove_panels().values()
            for key in ('topicPath', 'topicToRender') if key in config]


def layout_refs() -> List[Ref]:
    """Return every series both layouts plot."""
    refs = []
    for panel, config in foxglove_panels().items():
        for path in config.get('paths', ()):
            m = _FOXGLOVE_PATH.match(path['value'])
            assert m, (panel, path['value'])
            refs.append(Ref('foxglove', m['topic'], m['field'], int(m['index']), path['label']))
    for curve in ET.parse(PLOTJUGGLER).getroot().iter('curve'):
        m = _PLOTJUGGLER_CURVE.match(curve.get('name'))
        assert m, curve.get('name')
        refs.append(Ref('plotjuggler', m['topic'], m['field'], None, m['name']))
    return refs


def check_against_bag(path: Path, optional: tuple = (), namespace: str = NAMESPACE
                      ) -> Dict[str, int]:
    """
    Check every layout reference against a recording; return the message count per topic used.

    Each plotted topic is in the bag with messages whose ``name`` holds the plotted name (at
    the plotted index for Foxglove) and whose plotted field has a value there; each topic of
    the other panels is in the bag. Topics in ``optional`` may be absent (e.g. the true state
    of a real axis). ``namespace``: the one the bag's axis ran in (the layouts' ``/axis``
    replaced by it, as a user edits the layout for another axis).
    """
    def moved(topic: str) -> str:
        prefix = f'{NAMESPACE}/'
        return namespace + topic[len(NAMESPACE):] if topic.startswith(prefix) else topic
    refs = [r._replace(topic=moved(r.topic)) for r in layout_refs()]
    optional = tuple(moved(t) for t in optional)
    wanted = {r.topic for r in refs} | {moved(t) for t in foxglove_topics()}
    first: Dict[str, object] = {}
    with BagReader(path) as bag:
        for topic, _, _, data in bag.messages(sorted(wanted)):
            if topic.name not in first and topic.name != '/diagnostics':
                first[topic.name] = bag.decode(topic, data)
        counts = {name: info.count for name, info in bag.topics.items() if name in wanted}
    for topic in wanted - set(optional):
        assert counts.get(topic, 0) > 0, f'{topic}: not in the bag ({sorted(counts)})'
    for r in refs:
        msg = first.get(r.topic)
        if msg is None:
            assert r.topic in optional, r
            continue
        names, values = list(msg.name), list(getattr(msg, r.field))
        if r.index is not None:  # Foxglove: by index, the label names it
            assert r.index < len(values), (r, len(values))
            if r.topic.endswith(NAMED_RECORDS):  # a self-describing record: by its names
                assert names[r.index] == r.name, (r, names[r.index])
        else:  # PlotJuggler: by name
            assert r.name in names, (r, names)
            assert names.index(r.name) < len(values), (r, len(values))
    return counts
