"""What an estimator is: one definition, in per-sensor form, that every engine runs.

An estimator of ``G_hat_i`` is defined once, as what **one sensor** keeps and does
(:class:`Node`), and declared with its capabilities (:class:`Estimator`). The network
side, written once per kind of engine, runs that definition for every sensor: the
reference engine in one process (:mod:`consensus.estimators.swarm`), the processes engine
in each agent (``agents.agent.sensor``) over Zenoh. Both call the same methods in the same
order on the same plain floats, so they agree to the last bit.

One gradient step of sensor ``i``, as every engine runs it:

1. it moves with its own ``G_hat_i = n_alive * node.x`` (the Euler step of the law);
2. ``node.inject(phi_new, phi_old)`` with its new local term ``phi_i = c_i^2 g_i g_i^T``;
3. ``m`` rounds (``m = rounds_per_step``): ``payload = node.message(r, hood)`` is sent to
   every neighbour (or one block per neighbour, :attr:`Estimator.per_neighbour`), then
   ``node.update(r, hood, received)`` with what arrived.

Writing an estimator (docs/estimators.md, "Writing an estimator", has a complete example):

1. subclass :class:`Node` with what one sensor keeps (``x``, the flat row-major d * d
   state whose ``n_alive`` multiple is ``G_hat_i``, and anything else), and its
   ``inject``, ``message`` and ``update``; ``forget`` and ``admit`` if it survives
   departures;
2. subclass :class:`Estimator`: its ``name``, its capabilities, ``options`` (the keys of
   ``[network.estimator_options]`` with their defaults and checks) and ``node()``;
3. register it: a built-in in :data:`consensus.estimators.registry.BUILTIN`, an outside one
   by an entry point in the group ``sensor_swarm.estimators``;
4. for the vectorized engine, subclass :class:`~consensus.estimators.batch.Batch` (every sensor's state at once, on
   arrays: the same rounds as the nodes, every row at once) and name it in
   :attr:`Estimator.batched`. The network side on arrays
   (:class:`consensus.vectorized.batched.BatchedRounds`) runs it as :class:`Rounds
   <consensus.estimators.rounds.Rounds>` runs the nodes.
"""

from dataclasses import dataclass, field

from consensus.network.graphs import local_weights

__all__ = ["MISSED", "Estimator", "Hood", "Node", "Option", "Setup"]

#: What ``received`` holds for a lost message, for an estimator that
#: :attr:`~Estimator.hears_losses` (the others get None, as for a skip).
MISSED = "missed"


@dataclass(frozen=True)
class Hood:
    """Sensor ``i``'s neighbourhood in a round: its own weight, its neighbours and theirs.

    Attributes
    ----------
    i : int
    w_ii : float
    ids : tuple of int
        The neighbours, in increasing order (every sum over them runs in this order).
    weights : tuple of float
        ``w_ij`` for each of ``ids``.
    """

    i: int
    w_ii: float
    ids: tuple
    weights: tuple

    @classmethod
    def of(cls, i, w_ii, w):
        """Return the Hood of ``(w_ii, {j: w_ij})``, neighbours in increasing order."""
        ids = tuple(sorted(w))
        return cls(i, float(w_ii), ids, tuple(float(w[j]) for j in ids))

    @classmethod
    def heard(cls, i, degrees):
        """Return the Hood of Metropolis weights from the neighbours' degrees ``{j: deg_j}`` as last heard."""
        return cls.of(i, *local_weights(i, {i: len(degrees), **degrees}, degrees))


@dataclass(frozen=True)
class Setup:
    """What every sensor knows of the run before round 0 (the same in every engine).

    Attributes
    ----------
    n : int
        Sensors in the run at the start.
    dim : int
    edges : tuple of (int, int)
        The graph's edges ``(i, j)``, ``i < j``, sorted.
    weights : str
        ``network.weights``.
    rounds_per_step : int
    options : dict
        The estimator's resolved options (:meth:`Estimator.resolve`).
    robust : bool
        The run survives faults: weights come from the degrees heard, a lost message is
        None in ``received``, neighbours may leave and rejoin.
    """

    n: int
    dim: int
    edges: tuple
    weights: str
    rounds_per_step: int
    options: dict = field(default_factory=dict)
    robust: bool = False


@dataclass(frozen=True)
class Option:
    """One key of ``[network.estimator_options]``: its default and its check.

    ``check(value, key)`` returns the value to use or raises ValueError with a message
    that starts with ``key`` (the scenario loader turns it into a one-line error).
    """

    default: object
    check: object = None
    help: str = ""


class Node:
    """What one sensor keeps, and how it updates: the per-sensor form of an estimator.

    Attributes
    ----------
    x : list of float
        The state whose ``n_alive`` multiple is ``G_hat_i`` (row-major d * d floats; an
        estimator may keep more behind it, e.g. the information block of tracking). A
        method that changes it replaces it with a new list, never changes it in place
        (an agent reuses ``G_hat_i`` while ``x`` is the same object).
    """

    __slots__ = ("x",)

    def inject(self, phi_new, phi_old):
        """Take in the change of the local term after the move (before round 0).

        ``phi_new`` and ``phi_old`` are G's block (d * d floats); a state that carries more
        (tracking's information block, :meth:`shift`) keeps the rest of its local term.
        """
        raise NotImplementedError

    def message(self, r, hood):
        """Return round ``r``'s payload: a list of floats, or ``{j: list}`` per neighbour
        (or None, nothing new, for an estimator that :attr:`~Estimator.skips_rounds`)."""
        return self.x

    def update(self, r, hood, received):
        """Update from round ``r``'s payloads, a list aligned with ``hood.ids`` (None: lost)."""
        raise NotImplementedError

    def shift(self, offset, new, old):
        """The local term's entries from ``offset`` on change from ``old`` to ``new`` between steps.

        The information block of consensus-fusion tracking, when the sensor measures: the
        state must follow at once so that ``sum_i x_i = sum_i phi_i`` holds.
        """
        raise NotImplementedError(f"{type(self).__name__} cannot carry a block beyond G (tracking fusion)")

    def forget(self, j):
        """Neighbour ``j`` left the run: drop what this sensor keeps of it."""

    def admit(self, j):
        """Neighbour ``j`` (re)joins: their edge starts afresh at this step."""


class Estimator:
    """The declaration of an estimator: its name, capabilities, options and per-sensor form.

    Attributes
    ----------
    name : str
        The value of ``network.estimator``.
    survives_departures : bool
        ``sum_i x_i = sum_i phi_i`` holds over the sensors alive when one leaves (the run
        goes on after a crash; a departed sensor may rejoin).
    survives_loss : bool
        A lost message leaves no permanent bias.
    survives_link_changes : bool
        ``sum_i x_i = sum_i phi_i`` holds through a link that goes down (both ends
        :meth:`Node.forget`) or comes up (both ends :meth:`Node.admit`) between two steps,
        with weights from the degrees heard: it runs with ``network.links = "range"``.
    runs_with_faults : bool
        It may run under ``[faults]`` at all (dac does, biased).
    weights : tuple of str
        The ``network.weights`` it runs with.
    tracking_fusion : bool
        It can carry the information block of ``tracking.fusion = "consensus"``.
    per_neighbour : bool
        Its payload is one block per neighbour (``{j: list}``), else one for all.
    sends_before_move : bool
        Its round-0 payload is its state before :meth:`Node.inject` (an agent sends it
        before it moves, so the message is on the wire while it computes).
    graph_rounds : bool
        The graph sets its rounds a step (``rounds_per_step`` is resolved from it).
    sparse_rounds : bool
        It is a first-order dynamic average consensus
        (``x_i <- x_i + sum_j w_ij (x_j - x_i) + phi_i(new) - phi_i(old)``), so it runs in the
        event-triggered form on public copies (``network.trigger``,
        :mod:`consensus.estimators.sparse`) with the same fixed point.
    skips_rounds : bool
        Its node's :meth:`Node.message` may be None: nothing new this round, a header alone
        goes out and the neighbours get None (its sparse form).
    hears_losses : bool
        Its node tells a lost message (:data:`MISSED` in ``received``) from a skip (None):
        the event-triggered form under loss (:mod:`consensus.estimators.sparse_loss`).
    central_tracking : bool
        It runs the movers of ``tracking.fusion = "central"`` (the sensors' steps between
        two central filter updates).
    network_keys : tuple of str
        Keys of ``[network]`` of its own (``"momentum"`` of "accelerated").
    options : dict of str -> Option
        The keys of ``[network.estimator_options]``.
    batched : type or str or None
        Its batched form for the vectorized engine: a :class:`~consensus.estimators.batch.Batch` subclass (or
        ``"module:attribute"`` of one, imported when first used), or None (the vectorized
        engine refuses it).
    batched_run : str or None
        ``"module:function"`` of a whole plain run on arrays that replaces the generic one
        (:func:`consensus.vectorized.batched_runs.run_batched`), with the signature of
        :func:`consensus.vectorized.run_distributed` and the options as keywords: a fused,
        compiled fast path of the same arithmetic. None: the generic run.
    """

    name = ""
    survives_departures = False
    survives_loss = False
    survives_link_changes = False
    runs_with_faults = False
    weights = ("metropolis", "max_degree", "optimal")
    tracking_fusion = False
    per_neighbour = False
    sends_before_move = False
    graph_rounds = False
    sparse_rounds = False
    skips_rounds = False
    hears_losses = False
    central_tracking = False
    network_keys: tuple = ()
    options: dict = {}
    batched = None
    batched_run = None

    def resolve(self, table, prefix="network.estimator_options"):
        """Return the options of ``table`` checked, with the defaults filled in.

        Raises
        ------
        ValueError
            Naming the key (``network.estimator_options.<key>: ...``) of an unknown key or
            a value the option's check refuses.
        """
        table = dict(table or {})
        unknown = sorted(set(table) - set(self.options))
        if unknown:
            known = ", ".join(sorted(self.options)) or "none"
            raise ValueError(f"{prefix}.{unknown[0]}: not an option of network.estimator = "
                             f"{self.name!r} (its options: {known})")
        out = {}
        for key, option in self.options.items():
            value = table.get(key, option.default)
            out[key] = option.check(value, f"{prefix}.{key}") if option.check and key in table else value
        return out

    def resolve_network(self, net, edges, n):
        """Fill in the keys of the resolved ``[network]`` table ``net`` that the graph decides.

        Raises ValueError naming the key for a value the graph contradicts.
        """

    def summary_fields(self, net):
        """Return what the summary's ``network`` block says of this estimator beyond its name."""
        return {}

    def options_of(self, net):
        """Return the resolved options of a resolved ``[network]`` table (:attr:`Setup.options`)."""
        return self.resolve(net.get("estimator_options"))

    def batched_options(self, net):
        """Return the keywords of its batched form beyond the run's (the options, by default)."""
        return self.options_of(net)

    def rounds(self, setup, params):
        """Return the consensus rounds of one gradient step (``rounds_per_step``, or the graph's)."""
        return setup.rounds_per_step

    def prepare(self, setup):
        """Return what every sensor derives from the run before round 0 (same bits everywhere)."""
        return None

    def node(self, setup, params, i, phi):
        """Return sensor ``i``'s :class:`Node` at the start (or at a rejoin) with local term ``phi``.

        Parameters
        ----------
        setup : Setup
        params : object
            :meth:`prepare`'s result.
        i : int
        phi : sequence of float
            ``phi_i``, row-major d * d floats (with any further block an estimator carries).
        """
        raise NotImplementedError

    def batch(self, setup, params, phi, net):
        """Return every sensor's :class:`~consensus.estimators.batch.Batch` at the start, local terms ``phi`` (n, k), over ``net``."""
        return self.batched_form()(setup, params, phi, net)

    def batched_form(self):
        """Return the :class:`~consensus.estimators.batch.Batch` subclass of :attr:`batched` (importing it if named), or None."""
        form = self.batched
        if isinstance(form, str):
            import importlib

            module, attr = form.split(":")
            form = getattr(importlib.import_module(module), attr)
        return form

    def __repr__(self):
        return f"<estimator {self.name!r}>"
