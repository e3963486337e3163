"""
The lifecycle every node of the package follows: a ``rclpy.lifecycle.LifecycleNode``.

Design note. As ros2_controllers' controllers do, a node declares and validates its parameters
when it is constructed (the schema's rows, ``nodes/parameters.py``), and the standard lifecycle
services (``/<node>/change_state``, ``/<node>/get_state``, ``ros2 lifecycle set``) take it
through the managed states:

- *unconfigured*: parameters declared, ``/diagnostics`` reporting; nothing else exists.
- ``configure`` builds the core objects (their kernels warmed up), the publishers and the
  subscriptions; a configuration the builders refuse fails the transition (back to
  unconfigured, ERROR on /diagnostics with the reason).
- *inactive*: everything exists, nothing is processed or published.
- ``activate`` starts the timers and lets samples be processed and published.
- ``deactivate`` stops that (a voltage node publishes its fail-safe voltage once).
- ``cleanup`` and ``shutdown`` release the publishers, subscriptions, timers and core objects.

``/diagnostics`` reports the state in every state, for as long as the node exists.

With ``lifecycle.autostart`` (default true) the node configures and activates itself when it
is constructed, so ``ros2 run`` and the harness just run it; a refused configuration then
raises from the constructor, as an invalid parameter does. With ``lifecycle.autostart: false``
it waits in unconfigured for a lifecycle manager or ``ros2 lifecycle set``.
"""

from rclpy.lifecycle import LifecycleNode, TransitionCallbackReturn
from rclpy.publisher import Publisher
from rclpy.subscription import Subscription
from rclpy.timer import Timer

from mr_adaptive_control import params
from mr_adaptive_control.nodes import intra, parameters
from mr_adaptive_control.nodes.diagnostics import Diagnostics, ERROR, OK

SUCCESS = TransitionCallbackReturn.SUCCESS
FAILURE = TransitionCallbackReturn.FAILURE
ERROR_RETURN = TransitionCallbackReturn.ERROR


class ManagedNode(LifecycleNode):
    """
    A lifecycle node of the package: parameters at construction, /diagnostics in every state.

    ``schema`` is the node's name in :data:`mr_adaptive_control.params.NODES`. Subclasses
    implement :meth:`configure` (raise to refuse the configuration), :meth:`activate`,
    :meth:`deactivate` and :meth:`release` (undo :meth:`configure`; called on a partial
    configuration too), and report their state with ``self.diag``; the transitions here catch
    and report what those raise. ``counters()`` (a dict, read while configured) goes on
    /diagnostics with the status. ``active`` is true between activate and deactivate.
    """

    def __init__(self, name, schema, **kwargs):
        super().__init__(name, **kwargs)
        self.param_names = params.NODES[schema]
        self.params = parameters.declare(self, self.param_names)
        self.configured = False
        self.active = False
        self.refusal = None
        self.diag = Diagnostics(self, self.params['diagnostics_period'], self._counters)
        self.diag.report(OK, 'unconfigured')

    # subclasses ---------------------------------------------------------------------------
    def configure(self):
        """Build the core objects, publishers and subscriptions (raise to refuse)."""
        raise NotImplementedError

    def activate(self):
        """Start the timers; from now on samples are processed and outputs published."""
        raise NotImplementedError

    def deactivate(self):
        """Stop processing samples and publishing outputs; stop the timers."""
        raise NotImplementedError

    def release(self):
        """Destroy what :meth:`configure` made (whatever part of it exists)."""
        raise NotImplementedError

    def counters(self):
        """Counters reported on /diagnostics while configured."""
        return {}

    # start --------------------------------------------------------------------------------
    def autostart(self):
        """
        Configure and activate the node if its ``lifecycle.autostart`` is true.

        Raises what refused the configuration (a ConfigError: the executable prints it and
        exits 2).
        """
        if not self.params['lifecycle.autostart']:
            return
        if self.trigger_configure() != SUCCESS:
            raise self.refusal
        self.trigger_activate()

    # transitions (rclpy.lifecycle callbacks) ----------------------------------------------
    def on_configure(self, state):
        """Configure; a refusal leaves the node unconfigured with ERROR and the reason."""
        try:
            self.configure()
        except Exception as exc:  # noqa: B902 - any refusal fails the transition, reported
            self.refusal = exc
            self._release()
            self.diag.report(ERROR, f'configure refused: {exc}')
            self.diag.publish()
            return FAILURE
        self.refusal = None
        self.configured = True
        self.diag.report(OK, 'inactive: configured')
        self.diag.publish()
        return SUCCESS

    def on_activate(self, state):
        """Activate (see :meth:`activate`)."""
        self.active = True
        return self._transition('activate', self.activate)

    def on_deactivate(self, state):
        """Deactivate (see :meth:`deactivate`)."""
        self.active = False
        return self._transition('deactivate', self.deactivate)

    def on_cleanup(self, state):
        """Release everything; back to unconfigured."""
        self._release()
        self.diag.report(OK, 'unconfigured')
        self.diag.publish()
        return SUCCESS

    def on_shutdown(self, state):
        """Deactivate if active, release everything; finalized (diagnostics go on)."""
        if self.active:
            self.active = False
            self.deactivate()
        self._release()
        self.diag.report(OK, 'finalized')
        self.diag.publish()
        return SUCCESS

    def on_error(self, state):
        """Release everything after a transition raised: unconfigured, ERROR."""
        self.active = False
        self._release()
        self.diag.report(ERROR, 'a lifecycle transition failed: unconfigured')
        self.diag.publish()
        return SUCCESS

    def _transition(self, name, step):
        # rclpy turns an exception of a transition into ERROR without a word: say what it was
        try:
            step()
        except Exception as exc:  # noqa: B902 - reported, then on_error releases everything
            self.get_logger().error(f'{name} failed: {type(exc).__name__}: {exc}')
            return ERROR_RETURN
        self.diag.publish()
        return SUCCESS

    def _release(self):
        self.configured = False
        self.release()
        intra.release(self)

    def _counters(self):
        return self.counters() if self.configured else {}

    def destroy_node(self):
        """Stop processing (queued callbacks are ignored), leave intra-process, destroy."""
        self.active = False
        intra.release(self)
        return super().destroy_node()

    # helpers for subclasses ---------------------------------------------------------------
    def destroy_entity(self, entity):
        """Destroy a publisher (plain or intra-process), subscription or timer of this node."""
        entity = getattr(entity, 'dds', entity)      # an intra.LocalPublisher's own
        if isinstance(entity, Publisher):
            self.destroy_publisher(entity)
        elif isinstance(entity, Subscription):
            self.destroy_subscription(entity)
        elif isinstance(entity, Timer):
            self.destroy_timer(entity)
