"""
The README's commands run, its tables are what the code says, it stays a user's README.

Which commands: every fenced code block of README.md is a ``bash`` block (other fences, such
as ```sh, ```console or ```python, are refused, so no command hides in one), and
:func:`test_readme_block_runs` runs each block as one script with ``bash -eo pipefail`` (not
``-u``: colcon's ``install/setup.bash`` reads unset variables, as it may in a user's shell).
The script runs in a scratch directory that looks like the repository root: ``.venv`` (the
venv running pytest), ``install``, ``bags`` and ``config`` are symbolic links to the real ones,
and what the commands write (``runs/``, ``out/``, ``bench-results.json``) stays there. ``make``
lines run in the repository itself (``make -C``) with ``VENV`` set to that venv. The
environment is the one ``make demo`` gives (Makefile RUN_ENV: the install prefix on
AMENT_PREFIX_PATH, PYTHONPATH and PATH) with this test run's ROS_DOMAIN_ID and localhost-only
discovery (``conftest.ros_env``), plus ``MRAC_HALT_POLL_NS=keep``, so that a benchmark run as
root leaves the host's halt polling as it is.

Short runs: :data:`SHORTER` replaces a README line by one that runs the same command for less
time (a shorter duration, a later start, ``--quick``); :data:`PREPARED` names the files a line
needs that a scratch directory lacks (the ``scratch`` fixture makes them); :data:`EXCLUDED`
lists the lines not run, each with its reason. A key of any of the three that is no longer a
README line fails the test, so the lists cannot go stale.

Inline commands (in backticks in the text) are not run: the subcommands and options of an
``mrac ...`` span must be ones ``mrac``'s own parser has, and ``make X`` must name a Makefile
target. The results tables of ``mrac demo --offline`` are compared cell by cell with what the
command prints, and the topic table with the contract in ``topics.py``.
"""

import argparse
import os
import re
import shlex
import subprocess
import sys

import pytest

from mr_adaptive_control.cli import build_parser

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
README = os.path.join(REPO, 'README.md')
#: The venv running pytest: the scratch directory's ``.venv`` and make's ``VENV``.
VENV = sys.prefix

#: README line -> the line run instead (same command, shorter). ``{repo}``, ``{venv}`` and
#: ``{scratch}`` stand for the repository, :data:`VENV` and the scratch directory.
SHORTER = {
    'make demo': "make -C {repo} demo VENV={venv} ARGS='--duration 2 --out {scratch}/out/demo'",
    'mrac record runs/live-adaptive --duration 16 &':
        'mrac record runs/live-adaptive --duration 5 &',
    'mrac record runs/my-run --duration 10': 'mrac record runs/my-run --duration 1',
    'mrac replay bags/el-centro-adaptive --rate 0.5 --clock --topics /ground/acceleration':
        'mrac replay bags/el-centro-adaptive --rate 0.5 --clock --topics /ground/acceleration'
        ' --start 2.5 --wait 0',
    'mrac frf': 'mrac frf --duration 5',
}

#: README line -> reason it is not run.
EXCLUDED = {
    'make test': 'runs the whole suite, this test among them',
    'mrac demo --offline': 'test_readme_results_table_is_what_its_command_prints runs it and '
                           'compares its table with the README cell by cell',
    'mrac demo --offline --damper spencer': 'as mrac demo --offline',
    'mrac robustness --bags out/robustness/bags':
        'test_robustness.py runs the same study (shortened) with --bags and reads its table '
        'back from the bags, and test_study.py compares its table with this README; here it '
        'would add 40 s to the suite',
    'mrac robustness --from-bags out/robustness/bags': 'needs the bags of the line before',
    'make bench': 'over 100 s even with --quick (a seventh of the suite); its parts run in '
                  'test_bench.py (mrac bench --series 1 --quick, measured for real) and '
                  'test_bench_tuning.py (mrac bench --quick with the measurements replaced)',
    'mkdir -p ~/ws/src && cd ~/ws/src && git clone <this repository> mr_adaptive_control':
        'a clone from the network into the home directory; <this repository> is a placeholder',
    'cd ~/ws && pip install -r src/mr_adaptive_control/requirements.txt':
        'needs the ~/ws clone of the line before and the network',
    'colcon build --packages-select mr_adaptive_control && source install/setup.bash':
        'needs the ~/ws workspace and a full ROS 2 Jazzy install (the venv has no ROS underlay '
        'for a workspace outside this repository)',
    'ros2 run mr_adaptive_control plant --ros-args --params-file '
    'src/mr_adaptive_control/config/el_centro_adaptive.yaml':
        'the ros2 CLI is not on PyPI, so the venv has none; the block of `graph` and `mrac '
        'record` below runs the same executables from install/',
}

#: A bag as SIGKILL leaves it: the shipped adaptive bag's MCAP file cut at 60 %, no summary.
KILLED_RUN_CUT = 0.6

#: Lines of blocks that take more than 20-30 s even shortened (graph start-ups).
SLOW_LINES = ('make demo',)


def _fenced_blocks(text):
    """Return [(info string, [lines])] of the fenced code blocks of markdown ``text``."""
    blocks, current, info = [], None, None
    for line in text.splitlines():
        fence = re.match(r'^```(\S*)\s*$', line)
        if fence and current is None:
            info, current = fence.group(1), []
        elif fence:
            blocks.append((info, current))
            current = None
        elif current is not None:
            current.append(line)
    return blocks


def _command(line):
    """Return ``line`` without its trailing `` # comment`` and outer blanks."""
    return re.sub(r'\s+#\s.*$', '', line).strip()


def _bash_blocks():
    """Return the README's bash blocks as lists of command lines (comments stripped)."""
    with open(README) as handle:
        blocks = _fenced_blocks(handle.read())
    return [[_command(line) for line in lines if _command(line)]
            for info, lines in blocks if info == 'bash']


def _readme_lines():
    return {line for block in _bash_blocks() for line in block}


def _script(lines, scratch):
    """Return the bash script run for one README block: SHORTER applied, EXCLUDED dropped."""
    out = []
    for line in lines:
        if line in EXCLUDED:
            out.append(f': excluded: {shlex.quote(line)}')
            continue
        line = SHORTER.get(line, line)
        # Unquoted: make's command line and ARGS='...' take these paths as they are.
        out.append(line.format(repo=REPO, venv=VENV, scratch=scratch))
    return '\n'.join(out) + '\n'


@pytest.fixture(scope='module')
def scratch(tmp_path_factory):
    """Return a directory that looks like the repository root to the README's commands."""
    root = tmp_path_factory.mktemp('readme')
    os.symlink(VENV, root / '.venv')
    for name in ('install', 'bags', 'config'):
        os.symlink(os.path.join(REPO, name), root / name)
    killed = root / 'runs' / 'killed-run'
    killed.mkdir(parents=True)
    with open(os.path.join(REPO, 'bags', 'el-centro-adaptive', 'el-centro-adaptive_0.mcap'),
              'rb') as handle:
        data = handle.read()
    (killed / 'killed-run_0.mcap').write_bytes(data[:int(len(data) * KILLED_RUN_CUT)])
    return root


#: README line -> what the scratch directory holds for it (made by the ``scratch`` fixture).
PREPARED = {
    'mrac bag repair runs/killed-run': f'runs/killed-run/killed-run_0.mcap, the shipped adaptive '
                                       f'bag cut at {KILLED_RUN_CUT:.0%} as SIGKILL leaves it',
}


def _block_params():
    params = []
    for lines in _bash_blocks():
        marks = [pytest.mark.slow] if any(line in SLOW_LINES for line in lines) else []
        params.append(pytest.param(lines, id=lines[0][:40], marks=marks))
    return params


def run_block(lines, scratch, env, timeout=240):
    """Run one README block as a bash script in ``scratch``; return the CompletedProcess."""
    return subprocess.run(['bash', '-eo', 'pipefail', '-c', _script(lines, scratch)],
                          cwd=scratch, env=env, capture_output=True, text=True,
                          timeout=timeout, stdin=subprocess.DEVNULL)


@pytest.mark.ros
@pytest.mark.parametrize('lines', _block_params())
def test_readme_block_runs(lines, scratch, ros_env, install_prefix):
    env = dict(ros_env, MRAC_HALT_POLL_NS='keep')
    result = run_block(lines, scratch, env)
    assert result.returncode == 0, (
        f'README block failed (exit {result.returncode}):\n{_script(lines, scratch)}\n'
        f'--- stdout (tail)\n{result.stdout[-3000:]}\n--- stderr (tail)\n{result.stderr[-3000:]}')


def test_a_broken_readme_command_fails_its_block(scratch, ros_env, install_prefix):
    result = run_block(['mrac --help', 'mrac no-such-command'], scratch, ros_env, timeout=60)
    assert result.returncode == 2
    assert 'invalid choice' in result.stderr


def test_shortened_excluded_and_prepared_lines_are_readme_lines():
    readme = _readme_lines()
    for table in (SHORTER, EXCLUDED, PREPARED):
        stale = sorted(set(table) - readme)
        assert not stale, f'no longer a README command line: {stale}'
    assert set(SLOW_LINES) <= readme


def test_readme_has_no_other_shell_fences():
    with open(README) as handle:
        fences = {info for info, _ in _fenced_blocks(handle.read())}
    assert fences == {'bash'}, fences


def _inline_spans(text):
    """Return the inline code spans of markdown ``text`` outside fenced blocks."""
    outside = re.sub(r'^```.*?^```', '', text, flags=re.S | re.M)
    return re.findall(r'`([^`]+)`', outside)


def _subcommands(parser):
    """Return {name: subparser} of ``parser``'s subcommands; empty if it has none."""
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return action.choices
    return {}


def _check_mrac_words(words):
    """
    Assert that the subcommands and options of ``mrac WORDS`` exist.

    Positional arguments and option values (paths, numbers, ``DIR``) are not checked: an
    inline span names a command, it does not always spell a whole one.
    """
    parser = build_parser()
    for word in words:
        if re.fullmatch(r'-?[0-9.]+', word):
            continue
        if word.startswith('-'):
            options = {option for action in parser._actions for option in action.option_strings}
            assert word.split('=')[0] in options, f'{parser.prog}: no option {word}'
        elif _subcommands(parser):
            assert word in _subcommands(parser), f'{parser.prog}: no subcommand {word}'
            parser = _subcommands(parser)[word]


def test_inline_mrac_commands_name_real_subcommands_and_options():
    with open(README) as handle:
        spans = _inline_spans(handle.read())
    commands = [span.split()[1:] for span in spans if span.split()[:1] == ['mrac']]
    assert len(commands) > 10
    for words in commands:
        _check_mrac_words(words)


def test_inline_mrac_check_catches_unknown_subcommands_and_options():
    with pytest.raises(AssertionError, match='no option --no-such-option'):
        _check_mrac_words(['bench', '--no-such-option'])
    with pytest.raises(AssertionError, match='no subcommand run'):
        _check_mrac_words(['run', '--graph'])


def test_inline_make_targets_exist():
    with open(os.path.join(REPO, 'Makefile')) as handle:
        phony = re.search(r'^\.PHONY:(.*)$', handle.read(), re.M).group(1).split()
    with open(README) as handle:
        spans = _inline_spans(handle.read())
    targets = [span.split()[1] for span in spans if span.split()[:1] == ['make']
               and len(span.split()) > 1]
    assert targets
    unknown = sorted(set(targets) - set(phony))
    assert not unknown, f'README names make targets the Makefile lacks: {unknown}'


#: Development words a user's README and the dated notes do not need: history is in git log.
DEVELOPMENT_WORDS = re.compile(
    r'\bsession\b|\bruns? [a-e](?: / [a-e])*(?=[\s,;:.)])(?! [a-z])|tried and not taken'
    r'|\bthe issue\b|\bround \d', re.I)


def test_readme_is_short_and_free_of_development_history():
    with open(README) as handle:
        text = handle.read()
    # the parameter table is generated reference (test_params keeps it in sync): not counted
    prose = re.sub(r'<!-- parameter table: generated.*?<!-- end of parameter table -->', '',
                   text, flags=re.S)
    assert len(prose.splitlines()) < 320
    notes = [os.path.join(REPO, 'doc', name) for name in sorted(os.listdir(
        os.path.join(REPO, 'doc'))) if name.endswith('.md')]
    for path in [README] + notes:
        with open(path) as handle:
            found = DEVELOPMENT_WORDS.findall(handle.read())
        assert not found, f'{os.path.relpath(path, REPO)}: {found}'


def test_development_words_pattern_finds_run_letters_not_english():
    assert DEVELOPMENT_WORDS.findall('run e (session 4) and runs a / b')
    assert not DEVELOPMENT_WORDS.findall('to run a node, the runs of a day')


def test_readme_links_to_files_that_exist():
    with open(README) as handle:
        links = re.findall(r'\]\(([^)#]+)\)', handle.read())
    assert links
    missing = [link for link in links if not os.path.exists(os.path.join(REPO, link))]
    assert not missing, missing


#: The README's names of the strategies `mrac demo` prints.
README_STRATEGY = {'none': 'uncontrolled', 'passive-off': 'passive-off',
                   'passive-on': 'passive-on', 'lqg': 'LQG + inverse',
                   'clipped-optimal': 'clipped-optimal', 'adaptive': 'fully adaptive'}


def _table_rows(lines):
    """Return {first cell: [other cells]} of the markdown table at the start of ``lines``."""
    rows = {}
    for line in lines:
        if not line.startswith('|'):
            break
        cells = [cell.strip() for cell in line.strip().strip('|').split('|')]
        rows[cells[0]] = cells[1:]
    return rows


@pytest.mark.parametrize('caption, args', [
    ('El Centro ×5, paper-model damper (`mrac demo --offline`):', []),
    ('Spencer 1997 damper as plant (`mrac demo --offline --damper spencer`):',
     ['--damper', 'spencer']),
])
def test_readme_results_table_is_what_its_command_prints(caption, args, tmp_path, capsys):
    from mr_adaptive_control.cli import main
    assert main(['demo', '--offline', '--out', str(tmp_path)] + args) == 0
    printed = capsys.readouterr().out.splitlines()
    start = next(i for i, line in enumerate(printed) if line.startswith('| strategy'))
    measured = {README_STRATEGY.get(name, name): cells
                for name, cells in _table_rows(printed[start + 2:]).items()}
    with open(README) as handle:
        lines = handle.read().splitlines()
    at = lines.index(caption)
    readme = _table_rows(lines[at + 4:])
    assert set(readme) == set(measured.keys())
    for name, cells in readme.items():
        assert cells == measured[name][:len(cells)], name


def _plain(cell):
    """Return a table cell as text: no code backticks, 'a | b' spelt 'a or b' as in markdown."""
    return cell.replace('`', '').replace(' | ', ' or ')


def test_readme_topic_table_is_the_contract():
    from mr_adaptive_control import topics
    with open(README) as handle:
        lines = handle.read().splitlines()
    at = lines.index('| topic | type | publisher | content |')
    readme = [[_plain(cell) for cell in [name] + cells]
              for name, cells in _table_rows(lines[at + 2:]).items()]
    contract = [[_plain(text) for text in (topic.name, topic.type, topic.publisher, topic.content)]
                for topic in topics.CONTRACT]
    assert readme == contract
