"""
The bag subcommands of ``mrac``: bag info/repair, replay, record, identify, report, bags.

Design note: ``register(subparsers)`` adds them to ``mrac``'s parser (``cli.build_parser``
calls it once). Each command turns the bag tools' errors (``BagError``, ``BagWriteError``,
``ReplayError``, ``RecorderError``) into ``ConfigError``, which ``cli.main`` prints as one line
with exit code 2; warnings go to stderr as ``mrac: warning: ...`` lines. The commands that
need ROS (``replay``, ``record``, ``bags regenerate``) import rclpy only when run, so the
offline ones work without it.

- ``mrac bag info BAG [--json]``: topics, counts, rates, duration, gaps, drops.
- ``mrac bag repair BAG [--out DIR]``: rebuild summary, indexes and metadata.yaml into a copy.
- ``mrac replay BAG [--rate R] [--start S] [--topics ...] [--remap FROM:=TO ...] [--loop]
  [--clock]``: publish the bag with its timing.
- ``mrac record [OUT | --out OUT] [--topics ...] [--duration S]``: record a live graph.
- ``mrac identify BAG [-p NAME:=VALUE ...] [--json]``: the damper identifier re-run offline
  (``bag.identify``), with identifier parameters by their ROS names.
- ``mrac report BAG... --out DIR``: the paper's figures as PNG (``bag.report``).
- ``mrac bags regenerate [--out DIR] [--offline]``: rewrite the shipped example bags
  (``shipped_bags``).
"""

import json
import sys

import yaml

from mr_adaptive_control.bag.identify import format_identify, identify
from mr_adaptive_control.bag.info import bag_info, format_info
from mr_adaptive_control.bag.reader import BagError
from mr_adaptive_control.bag.repair import repair
from mr_adaptive_control.bag.report import report
from mr_adaptive_control.bag.writer import BagWriteError
from mr_adaptive_control.core.validation import ConfigError


def _warn(text):
    """Print one warning line on stderr."""
    print(f'mrac: warning: {text}', file=sys.stderr)


def _guarded(func, ros=False):
    """Wrap a command so the bag tools' errors become one-line ConfigErrors."""
    def command(args):
        errors = (BagError, BagWriteError)
        if ros:
            # here, not at the top: the ROS commands import rclpy only when run (module note)
            from mr_adaptive_control.nodes.recorder import RecorderError
            from mr_adaptive_control.nodes.replay import ReplayError
            errors += (RecorderError, ReplayError)
        try:
            return func(args)
        except errors as exc:
            raise ConfigError(str(exc).splitlines()[0] if str(exc) else type(exc).__name__) \
                from None
    command.__doc__ = func.__doc__
    return command


def _json_default(value):
    """Return JSON-able values for numpy scalars and arrays."""
    tolist = getattr(value, 'tolist', None)
    if tolist is not None:
        return tolist()
    return str(value)


def cmd_bag_info(args):
    """Print what a bag holds (``ros2 bag info``-like, or JSON)."""
    info = bag_info(args.bag, warn=None if args.json else _warn)
    if args.json:
        print(json.dumps(info, default=_json_default))
    else:
        text = format_info({**info, 'warnings': []})
        print(text)
    return 0


def cmd_bag_repair(args):
    """Rebuild a bag's indexes, summary and metadata.yaml into a new directory."""
    out = repair(args.bag, out=args.out, warn=_warn)
    print(f'repaired bag: {out}')
    return 0


def cmd_replay(args):
    """Publish a bag's messages with their original timing."""
    from mr_adaptive_control.nodes.replay import replay  # rclpy: only when run (module note)
    if not args.rate > 0.0:
        raise ConfigError(f'--rate must be > 0, got {args.rate}')
    if args.start < 0.0:
        raise ConfigError(f'--start must be >= 0, got {args.start}')
    counts = replay(args.bag, rate=args.rate, start=args.start, topics=args.topics or None,
                    remap=list(args.remap or ()), loop=args.loop, clock=args.clock,
                    wait_for_subscribers=args.wait, warn=_warn)
    print(f'replayed {sum(counts.values())} messages: '
          + ', '.join(f'{k} {v}' for k, v in sorted(counts.items())))
    return 0


def cmd_record(args):
    """Record topics of a live graph into a bag until Ctrl-C or --duration."""
    from mr_adaptive_control.nodes.recorder import default_bag_name, record  # rclpy, as above
    out = args.out_option or args.out or default_bag_name()
    if args.duration is not None and not args.duration > 0.0:
        raise ConfigError(f'--duration must be > 0, got {args.duration}')
    counts = record(out, topics=args.topics or None, duration=args.duration,
                    use_sim_time=args.use_sim_time)
    print(f'bag {out}: {sum(counts.values())} messages: '
          + ', '.join(f'{k} {v}' for k, v in sorted(counts.items())))
    return 0


def cmd_identify(args):
    """Re-run the damper identifier offline on a bag and print what it finds."""
    result = identify(args.bag, warn=None if args.json else _warn,
                      overrides=_parameter_overrides(args.param))
    result.pop('history')
    if args.json:
        print(json.dumps(result, default=_json_default))
    else:
        print(format_identify({**result, 'warnings': []}))
    return 0


def _parameter_overrides(items):
    """Return {name: value} of ``-p NAME:=VALUE`` items (values read as YAML, as ROS does)."""
    out = {}
    for item in items or ():
        name, sep, text = item.partition(':=')
        if not sep or not name:
            raise ConfigError(f'-p {item}: expected NAME:=VALUE, e.g. -p identifier.sigma_2:=500')
        try:
            out[name] = yaml.safe_load(text)
        except yaml.YAMLError:
            raise ConfigError(f'-p {item}: the value is not valid YAML') from None
    return out


def cmd_report(args):
    """Write the paper's figures (PNG) and a metrics table from one or more bags."""
    report(args.bags, args.out, warn=_warn)
    return 0


def cmd_bags_regenerate(args):
    """Rewrite the shipped example bags (bags/README.md says what they are)."""
    # here, not at the top: making the shipped bags runs the node graph (rclpy), as above
    from mr_adaptive_control import shipped_bags
    for path in shipped_bags.regenerate(args.out, graph=not args.offline, say=print):
        print(f'bag: {path}')
    return 0


def register(subparsers):
    """Add the bag subcommands to ``mrac``'s ``subparsers``."""
    bag = subparsers.add_parser('bag', help='bag tools: info, repair')
    bag_sub = bag.add_subparsers(dest='bag_command', required=True)
    info = bag_sub.add_parser('info', help='topics, counts, rates, duration, gaps, drops')
    info.add_argument('bag', help='bag directory or .mcap file')
    info.add_argument('--json', action='store_true', help='print one JSON object')
    info.set_defaults(func=_guarded(cmd_bag_info))
    rep = bag_sub.add_parser('repair', help='rebuild indexes, summary and metadata.yaml')
    rep.add_argument('bag', help='bag directory or .mcap file (only read)')
    rep.add_argument('--out', help='output directory (default: <bag>_repaired)')
    rep.set_defaults(func=_guarded(cmd_bag_repair))

    play = subparsers.add_parser('replay', help="publish a bag's topics with their timing")
    play.add_argument('bag', help='bag directory or .mcap file')
    play.add_argument('--rate', type=float, default=1.0, help='real-time factor (default 1)')
    play.add_argument('--start', type=float, default=0.0, help='skip the first S seconds')
    play.add_argument('--topics', nargs='+', help='replay only these topics')
    play.add_argument('--remap', nargs='+', metavar='FROM:=TO', help='rename topics')
    play.add_argument('--loop', action='store_true', help='repeat until Ctrl-C')
    play.add_argument('--clock', action='store_true',
                      help='publish /clock with the bag time (for use_sim_time nodes)')
    play.add_argument('--wait', type=float, default=2.0,
                      help='seconds to wait for subscribers before the first message')
    play.set_defaults(func=_guarded(cmd_replay, ros=True))

    rec = subparsers.add_parser('record', help='record a live graph into a bag')
    rec.add_argument('out', nargs='?', help='bag directory to create (default: '
                     'bags/record_<time>)')
    rec.add_argument('--out', dest='out_option', help='same as OUT')
    rec.add_argument('--topics', nargs='+', help='topics to record (default: the contract)')
    rec.add_argument('--duration', type=float, help='seconds to record (default: until Ctrl-C)')
    rec.add_argument('--use-sim-time', action='store_true',
                     help='log time from /clock (simulated time)')
    rec.set_defaults(func=_guarded(cmd_record, ros=True))

    ident = subparsers.add_parser('identify', help='re-run the damper identifier on a bag')
    ident.add_argument('bag', help='bag with /structure/state, /damper/force, '
                       '/damper/applied_voltage')
    ident.add_argument('--json', action='store_true', help='print one JSON object')
    ident.add_argument('-p', '--param', action='append', metavar='NAME:=VALUE',
                       help="an identifier parameter by the node's ROS name, over the bag's"
                       ' own (repeatable), e.g. -p identifier.sigma_2:=500')
    ident.set_defaults(func=_guarded(cmd_identify))

    report_cmd = subparsers.add_parser('report', help="the paper's figures (PNG) from bags")
    report_cmd.add_argument('bags', nargs='+', help='one or more bags (overlaid)')
    report_cmd.add_argument('--out', required=True, help='directory for the PNG files')
    report_cmd.set_defaults(func=_guarded(cmd_report))

    bags = subparsers.add_parser('bags', help='the shipped example bags')
    bags_sub = bags.add_subparsers(dest='bags_command', required=True)
    regen = bags_sub.add_parser('regenerate', help='rewrite the shipped example bags')
    regen.add_argument('--out', default=None, help='directory (default: the repository bags/)')
    regen.add_argument('--offline', action='store_true',
                       help='write the closed-loop runs from the offline runner, not the graph')
    regen.set_defaults(func=_guarded(cmd_bags_regenerate, ros=True))
