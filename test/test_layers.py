"""
The package's layers: what imports what, and what runs without ROS.

The layers, bottom up (a module may import its own layer and the ones below it):

1. ``core``: the numerics (numpy, numba) and the package root (``__version__``);
2. ``offline``: no ROS: the scenario library, the strategy table, the parameter schema, the
   topic contract as data, the CDR codec and the bag reading, writing and analysis modules
   (by default every ``bag`` module);
3. the ROS layer, itself in three: ``topics`` (the contract bound to rclpy, and the synthetic
   contract bags of the tests), ``nodes`` (the nodes over it, intra-process delivery
   included) and ``harness`` (builds and runs graphs of the nodes);
4. ``tools``: the command line, the bag commands, the shipped bags, the benchmarks.

The first tests read every module's imports with ``ast`` (imports inside functions included)
and fail on an import cycle and on an import that points up, naming the file and the line.
The last ones import the lower layers in a Python where every ROS package is unimportable and
compute something small with them.
"""

import ast
import json
import os
import re
import subprocess
import sys
import textwrap

import pytest

REPO_ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PACKAGE = 'mr_adaptive_control'
PACKAGE_DIR = os.path.join(REPO_ROOT, PACKAGE)

#: Layer name -> the modules in it, bottom up ('x.*': x's submodules; the most specific
#: entry decides, a module's own name before any pattern).
LAYERS = {
    'core': (PACKAGE, f'{PACKAGE}.core', f'{PACKAGE}.core.*'),
    'offline': tuple(f'{PACKAGE}.{name}' for name in (
        'scenario', 'strategies', 'params', 'builders', 'contract', 'cdr', 'bag', 'bag.*',
        'study', 'study.*')),
    'topics': (f'{PACKAGE}.topics', f'{PACKAGE}.bag.samples'),
    'nodes': (f'{PACKAGE}.nodes', f'{PACKAGE}.nodes.*'),
    'harness': (f'{PACKAGE}.harness', f'{PACKAGE}.harness.*'),
    'tools': tuple(f'{PACKAGE}.{name}' for name in (
        '__main__', 'cli', 'bag.commands', 'bag.robustness', 'shipped_bags', 'benchmarks',
        'benchmarks.*', 'netns', 'study.command')),
}
ORDER = list(LAYERS)


def _module_files():
    """Return {module name: path} of every Python file of the package (the source tree)."""
    modules = {}
    for root, dirs, files in os.walk(PACKAGE_DIR):
        dirs[:] = [d for d in dirs if d != '__pycache__']
        for name in files:
            if name.endswith('.py'):
                path = os.path.join(root, name)
                parts = os.path.relpath(path, REPO_ROOT)[:-3].split(os.sep)
                if parts[-1] == '__init__':
                    parts.pop()
                modules['.'.join(parts)] = path
    return modules


MODULES = _module_files()


def _imports(module, source, is_package=False):
    """Yield (imported package module, line) of every import statement of ``source``."""
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name in MODULES:
                    yield alias.name, node.lineno
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ''
            if node.level:
                parent = module.split('.')
                parent = parent[:len(parent) - node.level + is_package]
                base = '.'.join(parent + ([base] if base else []))
            for alias in node.names:
                target = f'{base}.{alias.name}'
                if target in MODULES:
                    yield target, node.lineno
                elif base in MODULES:
                    yield base, node.lineno


def _edges():
    """Return [(importer, imported, file:line)] between modules of the package."""
    edges = []
    for module, path in sorted(MODULES.items()):
        with open(path, encoding='utf-8') as stream:
            source = stream.read()
        for target, line in _imports(module, source, path.endswith('__init__.py')):
            if target != module:
                edges.append((module, target, f'{os.path.relpath(path, REPO_ROOT)}:{line}'))
    return edges


def _layer(module):
    """Return the index in :data:`ORDER` of ``module``'s layer, or None."""
    best, found = -1, None
    for index, name in enumerate(ORDER):
        for pattern in LAYERS[name]:
            if module == pattern:
                weight = len(pattern) + 1
            elif pattern.endswith('.*') and module.startswith(pattern[:-1]):
                weight = len(pattern) - 2
            else:
                continue
            if weight > best:
                best, found = weight, index
    return found


def _cycles(edges):
    """Return the strongly connected groups of more than one module (Tarjan's algorithm)."""
    graph = {}
    for a, b, _ in edges:
        graph.setdefault(a, set()).add(b)
    index, low, stack, on_stack, groups = {}, {}, [], set(), []

    def visit(node):
        index[node] = low[node] = len(index)
        stack.append(node)
        on_stack.add(node)
        for succ in sorted(graph.get(node, ())):
            if succ not in index:
                visit(succ)
                low[node] = min(low[node], low[succ])
            elif succ in on_stack:
                low[node] = min(low[node], index[succ])
        if low[node] == index[node]:
            group = []
            while True:
                member = stack.pop()
                on_stack.discard(member)
                group.append(member)
                if member == node:
                    break
            if len(group) > 1:
                groups.append(sorted(group))

    for node in sorted(graph):
        if node not in index:
            visit(node)
    return groups


def test_the_import_reader_sees_every_form_of_import():
    """Imports inside functions, of modules and of names, relative ones; cycles of them."""
    source = textwrap.dedent(f"""
        import json
        from {PACKAGE} import cdr, __version__
        from {PACKAGE}.bag.reader import open_bag


        def later():
            import {PACKAGE}.harness
            from . import topics
            from .nodes import graph
    """)
    assert list(_imports(f'{PACKAGE}.probe', source)) == [
        (f'{PACKAGE}.cdr', 3), (PACKAGE, 3), (f'{PACKAGE}.bag.reader', 4),
        (f'{PACKAGE}.harness', 8), (f'{PACKAGE}.topics', 9), (f'{PACKAGE}.nodes.graph', 10)]
    assert _cycles([('a', 'b', 'a.py:3'), ('b', 'c', 'b.py:1'), ('c', 'b', 'c.py:9'),
                    ('c', 'd', 'c.py:2')]) == [['b', 'c']]
    assert _layer(f'{PACKAGE}.nodes.plant') == ORDER.index('nodes')
    assert _layer(f'{PACKAGE}.core.plant') == ORDER.index('core')
    assert _layer(f'{PACKAGE}.bag.reader') == ORDER.index('offline')
    assert _layer(f'{PACKAGE}.bag.commands') == ORDER.index('tools')
    assert _layer(f'{PACKAGE}.nodesx') is None


def test_every_module_has_a_layer():
    """A new module gets a place in LAYERS before it is imported anywhere."""
    missing = sorted(m for m in MODULES if _layer(m) is None)
    assert not missing, f'modules in no layer of test_layers.LAYERS: {", ".join(missing)}'


def test_no_import_cycle():
    """No group of modules imports each other, counting imports inside functions."""
    edges = _edges()
    problems = []
    for group in _cycles(edges):
        inside = [f'  {where}: {a} -> {b}' for a, b, where in edges
                  if a in group and b in group]
        problems.append('cycle of ' + ', '.join(group) + ':\n' + '\n'.join(inside))
    assert not problems, '\n'.join(problems)


def _up_arrows(edges):
    """Return the messages of the imports of ``edges`` that point up a layer."""
    arrows = []
    for a, b, where in edges:
        la, lb = _layer(a), _layer(b)
        if la is not None and lb is not None and lb > la:
            arrows.append(f'{where}: {a} ({ORDER[la]} layer) imports {b} ({ORDER[lb]} layer)')
    return arrows


def test_the_up_arrow_check_names_the_import():
    """An import of a higher layer is reported with its place; one of a lower layer is not."""
    assert _up_arrows([(f'{PACKAGE}.bag.offline', f'{PACKAGE}.topics', 'offline.py:7'),
                       (f'{PACKAGE}.topics', f'{PACKAGE}.contract', 'topics.py:3')]) == [
        f'offline.py:7: {PACKAGE}.bag.offline (offline layer) imports {PACKAGE}.topics '
        '(topics layer)']


def test_no_import_points_up():
    """Each import goes to the module's own layer or one below it."""
    bad = _up_arrows(_edges())
    assert not bad, 'imports that point up a layer:\n' + '\n'.join(bad)


# -- without ROS --------------------------------------------------------------------------------
#: Top-level modules of ROS 2's Python side (rclpy, the rcl/rmw bindings, rosidl, the ament
#: index and every message or interface package): what a machine without ROS lacks.
ROS_MODULES = (r'^(rclpy|rpyutils|ament_index_python|rosidl_\w+|rcl_\w+|rmw\w*'
               r'|builtin_interfaces|\w+_msgs|\w+_interfaces)$')

_CHILD = textwrap.dedent(r"""
    import importlib.abc
    import json
    import os
    import re
    import sys
    import tempfile
    import traceback

    ROS = re.compile(sys.argv[1])


    class NoRos(importlib.abc.MetaPathFinder):
        def find_spec(self, name, path=None, target=None):
            if ROS.match(name.partition('.')[0]):
                raise ModuleNotFoundError(f'No module named {name!r} (ROS is blocked)',
                                          name=name)
            return None


    sys.meta_path.insert(0, NoRos())
    import numpy as np

    PACKAGE = 'mr_adaptive_control'


    def _sensor_bag(path):
        from mr_adaptive_control import cdr
        from mr_adaptive_control.bag.writer import BagWriter
        state = cdr.JointStateEncoder(['floor_1', 'damper_stroke'], 'ground', n_velocity=2)
        force = cdr.Vector3StampedEncoder('damper')
        voltage = cdr.JointStateEncoder(['damper_voltage'])
        with BagWriter(path, custom_data={'strategy': 'test'}) as writer:
            writer.add_topic('/structure/state', 'sensor_msgs/msg/JointState')
            writer.add_topic('/damper/force', 'geometry_msgs/msg/WrenchStamped')
            writer.add_topic('/damper/applied_voltage', 'sensor_msgs/msg/JointState')
            for k in range(400):
                ns = k * 1_000_000
                rate = 0.1 * np.sin(0.05 * k)
                writer.write('/structure/state', state.encode(ns, (0.0, rate), (0.0, rate)), ns)
                writer.write('/damper/force', force.encode(ns, 500.0 * rate), ns)
                writer.write('/damper/applied_voltage', voltage.encode(ns, (1.0,)), ns)
        return path


    def case_blocker(tmp):
        for name in ('rclpy', 'sensor_msgs.msg', 'mr_adaptive_control.topics'):
            try:
                __import__(name)
            except ImportError:
                continue
            raise AssertionError(f'{name} imported although ROS is blocked')


    def case_core(tmp):
        import pkgutil
        import mr_adaptive_control.core as core
        for info in pkgutil.iter_modules(core.__path__):
            __import__(f'{PACKAGE}.core.{info.name}')
        from mr_adaptive_control.core.dampers import PaperDamper
        from mr_adaptive_control.core.ground_motion import el_centro
        from mr_adaptive_control.core.plant import Plant
        from mr_adaptive_control.core.runner import run
        from mr_adaptive_control.core.signals import ConstantVoltage
        result = run(Plant(damper=PaperDamper(), ground_motion=el_centro()),
                     ConstantVoltage(1.0), 0.5)
        assert result.t.size == 500 and np.all(np.isfinite(result.x))
        assert np.max(np.abs(result.x)) > 0.0


    def case_cdr(tmp):
        from mr_adaptive_control import cdr
        data = cdr.JointStateEncoder(['a', 'b'], 'frame', n_velocity=1).encode(
            5_000_000_001, (1.5, -2.0), (0.25,))
        assert cdr.JointStateDecoder().decode(data) == (5_000_000_001, (1.5, -2.0), (0.25,))
        assert cdr.header_stamp_ns(data) == 5_000_000_001
        wrench = cdr.Vector3StampedEncoder('damper').encode(7, 1.0 / 3)
        assert cdr.fast_vector3_stamped(wrench) == (7, 1.0 / 3)
        assert cdr.header_stamp_ns(cdr.encode_clock(9)) == 9


    def case_bag_reader(tmp):
        from mr_adaptive_control.bag.info import bag_info
        from mr_adaptive_control.bag.reader import open_bag
        from mr_adaptive_control.bag.series import aligned, read_series
        path = _sensor_bag(os.path.join(tmp, 'reader'))
        bag = open_bag(path)
        assert bag.topics['/damper/force'].count == 400
        series = read_series(bag, ['/structure/state', '/damper/force'])
        ns, (i_state, i_force) = aligned(series['/structure/state'], series['/damper/force'])
        assert ns.size == 400
        rate = series['/structure/state'].velocity[i_state, 1]
        assert np.array_equal(series['/damper/force'].value[i_force], 500.0 * rate)
        assert bag_info(path)['topics']


    def case_bag_report(tmp):
        from mr_adaptive_control.bag.report import report
        path = _sensor_bag(os.path.join(tmp, 'report'))
        pngs = report([path], os.path.join(tmp, 'figures'), say=lambda text: None)
        assert pngs and all(os.path.isfile(p) for p in pngs)


    def case_bag_identify(tmp):
        from mr_adaptive_control.bag.identify import identify
        result = identify(_sensor_bag(os.path.join(tmp, 'identify')))
        assert len(result['theta_final']) == 5 and result['samples'] == 400


    def case_contract(tmp):
        from mr_adaptive_control import contract
        assert contract.BY_NAME['/structure/state'].type == 'sensor_msgs/msg/JointState'
        assert contract.BY_NAME['/plant/running'].qos.durability == 'transient_local'
        assert contract.floor_names(2) == ['floor_1', 'floor_2']
        assert len(contract.bundle_names(3)) == 5 + 3 * 3


    def case_bag_offline(tmp):
        from mr_adaptive_control import contract
        from mr_adaptive_control.bag.offline import write_run_bag
        from mr_adaptive_control.bag.reader import open_bag
        from mr_adaptive_control.core.plant import Plant
        from mr_adaptive_control.core.runner import run
        from mr_adaptive_control.core.signals import ConstantVoltage
        result = run(Plant(), ConstantVoltage(0.0), 0.1)
        path = write_run_bag(result, {'clock_period': 0.01}, 'passive-off', tmp, name='run')
        topics = open_bag(path).topics
        assert topics['/structure/state'].count == 100 and topics['/clock'].count == 10
        for name, info in topics.items():
            entry = contract.BY_NAME[name]
            assert info.type == entry.type, name
            offered = info.qos[0]
            assert (offered['history'], offered['depth'], offered['reliability'],
                    offered['durability']) == (entry.qos.history, entry.qos.depth,
                                               entry.qos.reliability, entry.qos.durability)
        from mr_adaptive_control.scenario import run_scenario
        _, result, _ = run_scenario('adaptive', {}, duration=0.05)
        path = write_run_bag(result, {}, 'adaptive', tmp, name='adaptive')
        assert open_bag(path).topics['/damper/estimate'].count == result.t.size


    def case_scenario(tmp):
        from mr_adaptive_control.scenario import run_scenario
        _, result, metrics = run_scenario('adaptive', {}, duration=0.2)
        assert result.t.size == 200 and np.all(np.isfinite(metrics['peak_abs_accel']))


    def case_strategies(tmp):
        from mr_adaptive_control import strategies
        values = strategies.scenario_values('lqg')
        from mr_adaptive_control.core.runner import run
        plant, controller = strategies.build('lqg', values, 1e-3)
        assert np.all(np.isfinite(run(plant, controller, 0.1).voltage))


    def case_study(tmp):
        from mr_adaptive_control.study import command
        from mr_adaptive_control.study.spec import parse_study
        study = parse_study({'records': ['el-centro'], 'duration': 1.5,
                             'strategies': ['adaptive', 'lqg']}, tmp, 'no-ros')
        outcome = command.run(study, tmp, workers=0, bag_dir=tmp + 'bags')
        assert outcome['computed'] == 3 and not outcome['failed']
        assert os.path.isfile(os.path.join(tmp, 'results.parquet'))
        assert len(os.listdir(tmp + 'bags')) == 3


    def case_params(tmp):
        from mr_adaptive_control import builders, params
        values = params.validate({'v_max': 2, 'identifier.force_max': 4.0e4})
        assert values == {'v_max': 2.0, 'identifier.force_max': 4.0e4}
        defaults = params.defaults(params.NODES['damper_identifier'])
        assert builders.build_identifier(defaults, 1e-3).force_max == 5.0e4


    results = {}
    with tempfile.TemporaryDirectory() as tmp:
        for name in sys.argv[2:]:
            try:
                globals()[f'case_{name}'](os.path.join(tmp, name) + os.sep)
                results[name] = None
            except Exception:  # noqa: B902 - reported to the test, which fails on it
                results[name] = traceback.format_exc(limit=-3)
    loaded = sorted(m for m in sys.modules if ROS.match(m.partition('.')[0]))
    results['loaded ROS modules'] = loaded or None
    print(json.dumps(results))
""")


CASES = ['blocker', 'core', 'contract', 'cdr', 'bag_reader', 'bag_report', 'bag_identify',
         'bag_offline', 'scenario', 'strategies', 'params', 'study']


@pytest.fixture(scope='module')
def without_ros():
    """Return {case: None or the traceback} of every case, run in one Python without ROS."""
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        [REPO_ROOT] + [p for p in os.environ.get('PYTHONPATH', '').split(os.pathsep) if p]))
    done = subprocess.run([sys.executable, '-c', _CHILD, ROS_MODULES, *CASES], env=env,
                          capture_output=True, text=True, timeout=240, check=False)
    assert done.returncode == 0, f'the child Python failed:\n{done.stderr[-3000:]}'
    return json.loads(done.stdout.strip().splitlines()[-1])


@pytest.mark.parametrize('case', CASES)
def test_runs_without_ros(case, without_ros):
    """The layers below the ROS layer import and compute with every ROS module blocked."""
    assert without_ros[case] is None, f'{case} without ROS:\n{without_ros[case]}'
    assert without_ros['loaded ROS modules'] is None, \
        f'ROS modules were loaded anyway: {without_ros["loaded ROS modules"]}'


def test_the_ros_pattern_names_what_the_ros_layer_imports():
    """ROS_MODULES matches the ROS packages the nodes import (so the blocker bites)."""
    pattern = re.compile(ROS_MODULES)
    for name in ('rclpy', 'rcl_interfaces', 'diagnostic_msgs', 'sensor_msgs', 'geometry_msgs',
                 'builtin_interfaces', 'rosgraph_msgs', 'std_msgs', 'ament_index_python',
                 'rosidl_runtime_py', 'rpyutils'):
        assert pattern.match(name), name
    for name in ('numpy', 'numba', 'rosbags', 'mcap', 'mcap_ros2', 'yaml', 'scipy'):
        assert not pattern.match(name), name
