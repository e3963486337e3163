"""
The example bags in ``bags/``: they still read, and they still are what the code produces.

If a test here fails after a change of the numerics (controller, identifier, plant), the bags
are stale: rerun the command in ``shipped.COMMAND`` and commit ``bags/``.
"""

import os
from pathlib import Path

import pytest

from mr_adaptive_control import shipped_bags as shipped
from mr_adaptive_control.bag.reader import open_bag

BAGS = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), 'bags')


@pytest.mark.parametrize('name', shipped.NAMES)
def test_shipped_bag_reads_with_rosbags(name):
    """Decode every message of the shipped bag with rosbags; counts are metadata.yaml's."""
    from rosbags.highlevel import AnyReader
    path = os.path.join(BAGS, name)
    assert os.path.isfile(os.path.join(path, 'metadata.yaml')), \
        f'{path} is missing: run `{shipped.COMMAND}`'
    counts = {}
    with AnyReader([Path(path)]) as reader:
        for connection, _, raw in reader.messages():
            reader.deserialize(raw, connection.msgtype)
            counts[connection.topic] = counts.get(connection.topic, 0) + 1
    bag = open_bag(path)
    assert not bag.warnings, bag.warnings
    assert counts == {t: info.count for t, info in bag.topics.items() if info.count}
    assert sum(os.path.getsize(f) for f in bag.files) < 3_000_000
    assert bag.custom_data['mr_adaptive_control.version']
    assert bag.custom_data['run_parameters'].startswith('{')


@pytest.mark.ros
def test_shipped_bags_match_what_the_code_produces(tmp_path):
    """Regenerated bags decode to the shipped values (1e-9 of each signal's peak)."""
    fresh = shipped.regenerate(tmp_path)
    stale = []
    for path in fresh:
        name = os.path.basename(path)
        stale.extend(f'{name}: {line}' for line in shipped.compare(os.path.join(BAGS, name),
                                                                   path))
    if stale:
        pytest.fail('the shipped bags no longer match the code (numerics changed?); rerun '
                    f'`{shipped.COMMAND}` and commit bags/:\n' + '\n'.join(stale[:20]))


def test_section_3c_bag_reidentifies():
    """`mrac identify` on the III.C bag gives its recorded estimates, converged within 2 s."""
    from mr_adaptive_control.bag.identify import identify
    result = identify(os.path.join(BAGS, shipped.SECTION_3C))
    assert result['recorded_estimate']['equal'], result['recorded_estimate']
    assert result['convergence_time_5pct_of_truth'] < 2.0
    assert result['rms_epsilon_last_1s'] < 0.02 * result['rms_epsilon_first_0.5s']


def test_compare_reports_a_change(tmp_path):
    """compare() names the topic whose values moved."""
    import numpy as np
    from mr_adaptive_control.bag.offline import _Cdr
    from mr_adaptive_control.bag.writer import BagWriter
    cdr = _Cdr()
    paths = []
    for i, bump in enumerate((0.0, 1e-6)):
        path = tmp_path / f'b{i}'
        with BagWriter(path) as writer:
            writer.add_topic('/damper/force', 'geometry_msgs/msg/WrenchStamped')
            for k in range(5):
                writer.write('/damper/force', cdr.wrench(k * 1000, 100.0 + k + bump * k),
                             k * 1000)
        paths.append(path)
    assert shipped.compare(paths[0], paths[0]) == []
    problems = shipped.compare(*paths)
    assert len(problems) == 1 and problems[0].startswith('/damper/force value')
    assert np.isfinite(float(problems[0].split('difference ')[1].split()[0]))
