"""
The host under the real-time rows: what it does meanwhile, and the settings they may use.

Read-only: CPU seconds of a process and the host's steal (the share of CPU time the
hypervisor gave to other machines), both from /proc. Settings: SCHED_FIFO for this process's
thread and its children (``MRAC_RT_PRIORITY``), and the KVM guest's idle polling
(/sys/module/haltpoll), a machine-wide setting that :class:`HostTuning` writes only when
enabled (``mrac bench --tune-host``).
"""

import contextlib
import os

DEFAULT_PRIORITY = 50
#: The KVM guest's idle polling (cpuidle driver haltpoll): how long an idle vCPU polls for
#: work before it halts. A halted vCPU is woken through the hypervisor, which costs the
#: cross-process graph a wake-up latency on almost every hop.
HALT_POLL_PATH = '/sys/module/haltpoll/parameters/guest_halt_poll_ns'
DEFAULT_HALT_POLL_NS = 1_000_000


def cpu_seconds(pid):
    """Return user+system CPU seconds of process ``pid`` from /proc (None if unreadable)."""
    try:
        with open(f'/proc/{pid}/stat') as handle:
            fields = handle.read().rsplit(')', 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')
    except (OSError, IndexError, ValueError):
        return None


def cpu_share(pid, before, seconds):
    """Return the share of one CPU process ``pid`` used since ``before`` (cpu_seconds)."""
    after = cpu_seconds(pid)
    if before is None or after is None:
        return float('nan')
    return (after - before) / seconds


def cpu_ticks():
    """Return (steal, total) CPU ticks of the machine from /proc/stat (None if unreadable)."""
    try:
        with open('/proc/stat') as handle:
            fields = [int(v) for v in handle.readline().split()[1:]]
    except (OSError, ValueError):
        return None
    # user nice system idle iowait irq softirq steal guest guest_nice; guest is in user
    return (fields[7], sum(fields[:8])) if len(fields) >= 8 else None


def steal_share(before):
    """
    Return the share of CPU time the hypervisor took from this machine since ``before``.

    A virtual machine's CPUs stop while the host runs others; a real-time row measured then
    is late for reasons outside the graph, so each row reports it.
    """
    after = cpu_ticks()
    if before is None or after is None or after[1] == before[1]:
        return float('nan')
    return (after[0] - before[0]) / (after[1] - before[1])


def rt_priority():
    """Return the SCHED_FIFO priority of the real-time rows (None: none)."""
    value = os.environ.get('MRAC_RT_PRIORITY')
    if value is None:
        return DEFAULT_PRIORITY if hasattr(os, 'geteuid') and os.geteuid() == 0 else None
    try:
        priority = int(value)
    except ValueError:
        return None
    return priority if 1 <= priority <= 99 else None


@contextlib.contextmanager
def scheduling(priority):
    """
    Run the block with this thread under SCHED_FIFO ``priority`` (None: SCHED_OTHER).

    Threads created inside (a new rclpy context's middleware threads) inherit it; the thread
    goes back to SCHED_OTHER at the end. Yields the policy actually in force, as text.
    """
    if not priority or not hasattr(os, 'sched_setscheduler'):
        yield 'SCHED_OTHER'
        return
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except OSError as exc:
        yield f'SCHED_OTHER (SCHED_FIFO refused: {exc.strerror})'
        return
    try:
        yield f'SCHED_FIFO {priority}'
    finally:
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))


def halt_poll_ns():
    """
    Return the guest halt-poll time (ns) tuning sets, from ``MRAC_HALT_POLL_NS``.

    Unset: :data:`DEFAULT_HALT_POLL_NS`; a number of ns >= 0: that; anything else (``keep``):
    None, the machine's setting is left as it is.
    """
    value = os.environ.get('MRAC_HALT_POLL_NS')
    if value is None:
        return DEFAULT_HALT_POLL_NS
    try:
        ns = int(value)
    except ValueError:
        return None
    return ns if ns >= 0 else None


def _read_number(path):
    with open(path) as f:
        return int(f.read())


def _write_number(path, value):
    with open(path, 'w') as f:
        f.write(str(value))


@contextlib.contextmanager
def idle_polling(ns, path=HALT_POLL_PATH, tune=True):
    """
    Run the block with the guest's idle vCPUs polling up to ``ns`` before they halt.

    A machine setting, like SCHED_FIFO a lab would make on a real-time VM; it is restored at
    the end. Nothing changes if ``ns`` is None, the guest has no haltpoll driver, the write
    is refused (not root), or ``tune`` is false (the block runs under the machine's own
    setting, marked "not tuned" where tuning would set ``ns``). Yields the setting in force,
    as text.
    """
    try:
        before = _read_number(path)
    except (OSError, ValueError):
        yield 'no haltpoll cpuidle driver'
        return
    if ns is None or ns == before:
        yield f'{before} ns'
        return
    if not tune:
        yield f'{before} ns, not tuned'
        return
    try:
        _write_number(path, ns)
    except OSError as exc:
        yield f'{before} ns (setting {ns} refused: {exc.strerror})'
        return
    try:
        yield f'{ns} ns (was {before}, restored after)'
    finally:
        _write_number(path, before)


class HostTuning:
    """
    The machine settings of the real-time rows, changed only if ``enabled``.

    ``enabled`` is ``mrac bench --tune-host``. Without it the rows run under the machine's
    settings as they are, and :meth:`note` says what the flag would change.
    """

    def __init__(self, enabled, path=HALT_POLL_PATH):
        self.enabled = enabled
        self.path = path

    def idle_polling(self, ns):
        """Return the context of a block under guest halt polling ``ns`` (None: as it is)."""
        return idle_polling(ns, self.path, tune=self.enabled)

    def note(self, ns):
        """Return the line saying the host was not tuned and what the flag would change."""
        try:
            current = _read_number(self.path)
        except (OSError, ValueError):
            return ('host not tuned: --tune-host would change nothing here (no haltpoll '
                    'cpuidle driver)')
        planned = 'leave it as it is (MRAC_HALT_POLL_NS)' if ns is None else f'set it to {ns} ns'
        return (f"host not tuned: guest halt polling left at the machine's {current} ns; "
                f'--tune-host would {planned} for the real-time rows (0 ns for the rows '
                f'without halt polling) and restore it after, by writing {self.path}')
