"""
The bag subcommands of ``mrac``: exit codes, one-line errors, identify, report, excitation.

A 1.5 s lockstep graph run of the fully adaptive controller is recorded once (harness with an
in-process recorder); ``mrac identify`` on it must give the recorded ``/damper/estimate`` to
1e-9, and ``mrac simulate --excitation BAG --controller lqg`` must play its ground acceleration
sample for sample. Commands run in-process through ``cli.main`` (stdout/stderr captured).
"""

import json
import os

import numpy as np
import pytest

from mr_adaptive_control import cli, scenario
from mr_adaptive_control.bag.samples import write_synthetic_bag
from mr_adaptive_control.scenario import EL_CENTRO


def _mrac(capsys, *argv):
    """Run ``mrac argv``; return (exit code, stdout, stderr)."""
    code = cli.main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def _one_line_error(code, err):
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith('mrac: error: '), err
    assert 'Traceback' not in err


@pytest.fixture(scope='module')
def graph_bag(tmp_path_factory):
    """Record 1.5 s of the adaptive El Centro run through the lockstep graph; return the bag."""
    from mr_adaptive_control import harness
    run = harness.run_graph('adaptive', dict(EL_CENTRO), 1.5,
                            bag_dir=tmp_path_factory.mktemp('graph'))
    return run.bag


@pytest.fixture(scope='module')
def offline_lqg_bag(tmp_path_factory):
    """Write 1.5 s of the offline LQG run as a bag; return it."""
    from mr_adaptive_control import strategies
    from mr_adaptive_control.bag.offline import write_run_bag
    _, result, _ = scenario.run_scenario('lqg', dict(EL_CENTRO), 1.5)
    values = strategies.scenario_values('lqg', **EL_CENTRO)
    return write_run_bag(result, values, 'lqg', tmp_path_factory.mktemp('offline'))


@pytest.fixture
def bad_bags(tmp_path):
    """Return {case: path} of unusable inputs."""
    good = tmp_path / 'good'
    write_synthetic_bag(good, duration=0.05, rate_hz=100)
    mcap = next(p for p in good.iterdir() if p.suffix == '.mcap')
    cases = {'missing': tmp_path / 'nope'}
    cases['sqlite'] = tmp_path / 'x.db3'
    cases['sqlite'].write_bytes(b'SQLite format 3\x00' + bytes(100))
    cases['text'] = tmp_path / 'x.mcap'
    cases['text'].write_text('not a bag\n')
    cases['empty_dir'] = tmp_path / 'empty'
    cases['empty_dir'].mkdir()
    cases['foreign_storage'] = tmp_path / 'sqlite_bag'
    cases['foreign_storage'].mkdir()
    (cases['foreign_storage'] / 'metadata.yaml').write_text(
        'rosbag2_bagfile_information:\n  version: 5\n  storage_identifier: sqlite3\n'
        '  relative_file_paths: [a.db3]\n')
    cases['header_only'] = tmp_path / 'cut.mcap'
    cases['header_only'].write_bytes(mcap.read_bytes()[:8])
    return cases


@pytest.mark.parametrize('case', ['missing', 'sqlite', 'text', 'empty_dir', 'foreign_storage'])
def test_bag_info_bad_bags_one_line_exit_2(capsys, bad_bags, case):
    """Missing, foreign or unsupported input: one error line, exit 2, for every bag command."""
    path = bad_bags[case]
    for argv in (('bag', 'info', path), ('bag', 'info', path, '--json'), ('identify', path),
                 ('report', path, '--out', path.parent / 'report')):
        code, _, err = _mrac(capsys, *argv)
        _one_line_error(code, err)


def test_bag_info_and_json(capsys, tmp_path):
    """A good bag: exit 0, the text lists every topic, --json is one JSON object."""
    bag = tmp_path / 'bag'
    counts = write_synthetic_bag(bag, duration=0.1, rate_hz=100)
    code, out, err = _mrac(capsys, 'bag', 'info', bag)
    assert code == 0 and err == ''
    for topic, count in counts.items():
        assert f'Topic: {topic} |' in out and f'Count: {count}' in out
    code, out, _ = _mrac(capsys, 'bag', 'info', bag, '--json')
    info = json.loads(out)
    assert code == 0 and {t['name']: t['count'] for t in info['topics']} == counts


def test_bag_repair_cli(capsys, tmp_path):
    """A bag cut mid-file (no summary) warns, is repaired into --out and then reads cleanly."""
    bag = tmp_path / 'bag'
    write_synthetic_bag(bag, duration=2.0, rate_hz=1000, chunk_size=16 * 1024)
    mcap = next(p for p in bag.iterdir() if p.suffix == '.mcap')
    data = mcap.read_bytes()
    mcap.write_bytes(data[:len(data) * 2 // 3])
    code, out, err = _mrac(capsys, 'bag', 'info', bag)
    assert code == 0 and 'mrac: warning:' in err
    fixed = tmp_path / 'fixed'
    code, out, err = _mrac(capsys, 'bag', 'repair', bag, '--out', fixed)
    assert code == 0 and str(fixed) in out
    code, out, err = _mrac(capsys, 'bag', 'info', fixed, '--json')
    info = json.loads(out)
    assert code == 0 and info['complete'] and not info['warnings']
    assert mcap.read_bytes() == data[:len(data) * 2 // 3]      # the input is untouched


def test_identify_equals_recorded_estimates(capsys, graph_bag):
    """`mrac identify` on a lockstep bag reproduces /damper/estimate (1e-9 of each peak)."""
    code, out, err = _mrac(capsys, 'identify', graph_bag, '--json')
    assert code == 0, err
    result = json.loads(out)
    compared = result['recorded_estimate']
    assert compared['compared_samples'] == result['samples'] == 1501
    assert compared['equal'] and compared['max_difference_of_peak'] <= 1e-9, compared
    assert result['parameters']['identifier.known_s0a0'] == 600.0
    assert result['physical']['sigma_2'] == 440.0
    code, out, _ = _mrac(capsys, 'identify', graph_bag)
    assert code == 0
    for text in ('final theta_M: theta_1 =', 'physical: sigma_a =', 'RMS epsilon:',
                 'settling time',
                 'recorded /damper/estimate: 1501 samples compared, equal to the re-run'):
        assert text in out


def test_identify_without_the_topics_one_line(capsys, tmp_path):
    """A bag without the identifier's inputs: one error line naming them, exit 2."""
    bag = tmp_path / 'bag'
    write_synthetic_bag(bag, duration=0.05, rate_hz=100, names={'/damper/force'})
    code, _, err = _mrac(capsys, 'identify', bag)
    _one_line_error(code, err)
    assert '/structure/state' in err and '/damper/applied_voltage' in err


def test_report_writes_the_figures(capsys, graph_bag, offline_lqg_bag, tmp_path):
    """Adaptive (graph) and LQG (offline) overlaid: every PNG written, LQG left out of 9/10."""
    from mr_adaptive_control.bag.report import FIGURES
    out = tmp_path / 'report'
    code, text, err = _mrac(capsys, 'report', graph_bag, offline_lqg_bag, '--out', out)
    assert code == 0, err
    for name, _, _ in FIGURES.values():
        path = out / name
        assert path.is_file() and path.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n', name
        assert path.stat().st_size > 10_000
    assert 'fig9:' in text and '(without lqg' in text
    rows = json.loads((out / 'metrics.json').read_text())
    assert [r['label'] for r in rows] == ['adaptive', 'lqg']
    # the RMS values are over the bags' 1.5 s (graph: samples 0..N, offline: 0..N-1), said so
    assert [r['window_s'] for r in rows] == [[0.0, 1.5], [0.0, 1.499]]
    table = (out / 'metrics.md').read_text()
    assert '| adaptive | 0..1.5 |' in table and '| lqg | 0..1.499 |' in table
    assert "over each bag's window" in table and table in text


def test_report_skips_figures_without_topics(capsys, tmp_path):
    """A bag with only /damper/force: every figure skipped, saying which topic is missing."""
    bag = tmp_path / 'bag'
    write_synthetic_bag(bag, duration=0.05, rate_hz=100, names={'/damper/force'})
    out = tmp_path / 'report'
    code, text, _ = _mrac(capsys, 'report', bag, '--out', out)
    assert code == 0
    assert 'fig3: skipped (no bag has /damper/estimate)' in text
    assert 'fig11: skipped (no bag has /damper/force_command and /damper/force)' in text
    assert not [p for p in os.listdir(out) if p.endswith('.png')]


def test_recorded_excitation_rerun_with_another_controller(capsys, graph_bag, tmp_path):
    """`mrac simulate --excitation BAG --controller lqg` plays the bag's ground acceleration."""
    from mr_adaptive_control.bag.excitation import ground_motion_from_bag
    out = tmp_path / 'run'
    code, _, err = _mrac(capsys, 'simulate', '--excitation', graph_bag, '--controller', 'lqg',
                         '--out', out, '--json')
    assert code == 0, err
    played = np.load(out / 'histories.npz')['ground_acc']
    recorded = ground_motion_from_bag(graph_bag).acceleration
    assert recorded.size == 1501 and played.size >= recorded.size
    assert np.array_equal(played[:recorded.size], recorded)
    assert np.all(played[recorded.size:] == 0.0)
    assert np.max(np.abs(recorded)) > 1.0


def test_bad_excitation_bag_one_line(capsys, bad_bags):
    """A broken bag as excitation: one error line, exit 2."""
    code, _, err = _mrac(capsys, 'simulate', '--excitation', bad_bags['text'], '--duration',
                         '0.1')
    _one_line_error(code, err)


@pytest.mark.ros
def test_replay_and_record_cli(capsys, tmp_path):
    """`mrac record OUT --duration` records a `mrac replay`; bad replay options exit 2."""
    import threading
    import time
    bag = tmp_path / 'source'
    write_synthetic_bag(bag, duration=0.2, rate_hz=100, names={'/damper/force'})
    out = tmp_path / 'recorded'
    codes = {}
    thread = threading.Thread(target=lambda: codes.update(rec=cli.main(
        ['record', str(out), '--topics', '/damper/force', '--duration', '6'])))
    thread.start()
    time.sleep(1.5)
    codes['replay'] = cli.main(['replay', str(bag), '--rate', '2', '--wait', '3'])
    thread.join(timeout=30)
    text, err = capsys.readouterr()
    assert codes == {'rec': 0, 'replay': 0}, err
    assert 'replayed 20 messages' in text
    from mr_adaptive_control.bag.reader import open_bag
    assert open_bag(out).topics['/damper/force'].count == 20
    code, _, err = _mrac(capsys, 'replay', bag, '--rate', '0')
    _one_line_error(code, err)
    code, _, err = _mrac(capsys, 'replay', tmp_path / 'nope')
    _one_line_error(code, err)
    code, _, err = _mrac(capsys, 'replay', bag, '--remap', 'bad')
    _one_line_error(code, err)


#: Another damper than the package's (0.7-1.4x its parameters; sigma_0 a_0 = 800 1/m).
FOREIGN_DAMPER = {'sigma_a': 1.0872e5 * 1.2 * 0.8, 'sigma_0': 4.9616e5 * 1.2 * 1.3,
                  'sigma_1': 1400.0, 'sigma_2': 300.0, 'sigma_b': 4400.0 * 0.7,
                  'a_0': 800.0 / (4.9616e5 * 1.2 * 1.3)}


@pytest.fixture(scope='module')
def foreign_bag(tmp_path_factory):
    """Write the III.C experiment on FOREIGN_DAMPER with rosbags' writer (no custom_data)."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from mr_adaptive_control.bag.msgdefs import typestore
    from mr_adaptive_control.shipped_bags import section_3c_inputs
    from mr_adaptive_control.core.dampers import PaperDamper
    store = typestore()
    types = store.types
    dt = 1e-3
    t, velocity, voltage = section_3c_inputs(dt, 4.0)
    damper = PaperDamper(**FOREIGN_DAMPER)
    z = damper.initial_state()
    path = tmp_path_factory.mktemp('foreign') / 'bag'
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        joint, wrench = 'sensor_msgs/msg/JointState', 'geometry_msgs/msg/WrenchStamped'
        state = writer.add_connection('/structure/state', joint, typestore=store)
        force_conn = writer.add_connection('/damper/force', wrench, typestore=store)
        applied_conn = writer.add_connection('/damper/applied_voltage', joint, typestore=store)
        for k in range(velocity.size - 1):
            ns = 10**9 + k * 10**6
            header = types['std_msgs/msg/Header'](
                stamp=types['builtin_interfaces/msg/Time'](sec=ns // 10**9, nanosec=ns % 10**9),
                frame_id='')
            applied = voltage[k - 1] if k else 0.0
            force, _ = damper.force(z, 0.0, velocity[k], applied)
            vec = types['geometry_msgs/msg/Vector3']
            messages = (
                (state, joint, types[joint](header=header, name=['damper_stroke'],
                                            position=np.zeros(1),
                                            velocity=np.array([velocity[k]]),
                                            effort=np.zeros(0))),
                (force_conn, wrench, types[wrench](header=header, wrench=types[
                    'geometry_msgs/msg/Wrench'](force=vec(x=force, y=0.0, z=0.0),
                                                torque=vec(x=0.0, y=0.0, z=0.0)))),
                (applied_conn, joint, types[joint](header=header, name=['damper_voltage'],
                                                   position=np.array([applied]),
                                                   velocity=np.zeros(0), effort=np.zeros(0))))
            for conn, type_name, msg in messages:
                writer.write(conn, ns, bytes(store.serialize_cdr(msg, type_name)))
            z = damper.advance(z, velocity[k], velocity[k + 1], voltage[k], dt, 10)
    return path, PaperDamper(**FOREIGN_DAMPER).theta


def _theta_error(result, truth):
    return float(np.max(np.abs(np.array(result['theta_final'][:4]) - truth[:4])
                        / np.abs(truth[:4])))


def test_identify_a_foreign_damper_with_its_parameters(capsys, foreign_bag):
    """A bag with no parameters warns; -p with the damper's sigma_2, s0a0 identifies it."""
    path, truth = foreign_bag
    code, out, err = _mrac(capsys, 'identify', path)
    assert code == 0, err
    assert 'carries no identifier parameters' in err and 'identifier.sigma_2 = 440' in err
    assert 'identifier.known_s0a0 = 600' in err
    code, out, err = _mrac(capsys, 'identify', path, '--json')
    assumed = json.loads(out)
    assert any('carries no identifier parameters' in w for w in assumed['warnings'])
    code, out, err = _mrac(capsys, 'identify', path, '--json', '-p',
                           'identifier.sigma_2:=300', '-p', 'identifier.known_s0a0:=800')
    assert code == 0, err
    given = json.loads(out)
    assert given['warnings'] == [] and given['overridden'] == [
        'identifier.known_s0a0', 'identifier.sigma_2']
    assert given['parameters']['identifier.sigma_2'] == 300.0
    wrong, right = _theta_error(assumed, truth), _theta_error(given, truth)
    print(f'theta_1..4 worst error: {wrong:.3f} with the defaults, {right:.4f} with -p;'
          f" RMS eps last 1 s {assumed['rms_epsilon_last_1s']:.3g} vs"
          f" {given['rms_epsilon_last_1s']:.3g} N")
    assert right < 0.05 < wrong
    assert given['rms_epsilon_last_1s'] < 0.5 * assumed['rms_epsilon_last_1s']


@pytest.mark.parametrize('item, message', [
    ('identifier.sigma_22:=1', "unknown identifier parameter 'identifier.sigma_22'"),
    ('identifier.sigma_2:=-1', 'given with -p: identifier.sigma_2 must be in [0.0, '),
    ('identifier.sigma_2:=abc', 'identifier.sigma_2 must be a number'),
    ('identifier.sigma_2=1', 'expected NAME:=VALUE'),
])
def test_identify_refuses_a_bad_parameter(capsys, foreign_bag, item, message):
    """A bad -p is one line naming the parameter and the rule, exit 2."""
    code, out, err = _mrac(capsys, 'identify', foreign_bag[0], '-p', item)
    _one_line_error(code, err)
    assert message in err, err
