"""Rerun a method's estimator and allocator blocks, tick by tick, on a recorded stream.

The loop is the estimate-and-allocate half of `GraspMethod.transport_step`, on the recorded
observations (`stream.ObservationStream`), through the loop's own `allocate_or_hold` and
`rebuilt`:

    new grasp (approach / closing)  -> every block resets, the held targets are forgotten
    transport tick (a good frame)   -> estimate = estimator.observe(obs)
                                       allocator.observe(obs, dt)
                                       targets = allocator.allocate(obs, estimate, dt)
                                       (a failure holds the last good targets, as the loop)
    parameters changed              -> the blocks that read a changed block are rebuilt and
                                       take over their predecessor's state (`update_params`)

The estimator never reads the allocator's answers, so the replay runs in two passes with
the same numbers as the loop's interleaving: the estimator blocks over every transport tick
(`estimate_pass`), then the allocator blocks on those estimates. On two cores the estimator
pass runs in a forked process while this one steps the allocator (`replay(parallel=)`), so a
what-if of an estimator parameter costs about what one of an allocator parameter does. When
the what-if changes no parameter the estimator reads (and keeps the method), the estimator
would see what it saw and answer what it answered: the recorded estimates (exact, float64)
then stand in for it (`reuse_estimates`), where the recording keeps every part of them the
allocator reads (not the improved method's reflex parts: `UNRECORDED_ESTIMATES`).

Open loop: the recorded contacts do not respond to the replayed targets. The tracker (force
PID) is left out: what it would command depends on forces that would then have been
different. `dt` is taken from the recorded rig times (the blocks replayed do not read it).
"""

from __future__ import annotations

import gc
import multiprocessing
import os
import time
from dataclasses import dataclass

import numpy as np

from tacdexgrasp.control.blocks import Estimate
from tacdexgrasp.control.params import ControllerParams
from tacdexgrasp.control.registry import COMPOSITIONS, METHODS
from tacdexgrasp.control.tacdexgrasp_method import DEFAULT_DT, allocate_or_hold, rebuilt
from tacdexgrasp.core.types import FINGERS
from tacdexgrasp.whatif.stream import GRASP_STAGES, TRANSPORT_STAGES, ObservationStream

NOT_REPLAYABLE: dict[str, str] = {
    "cop": "its slip grip reads each pad's centre of pressure from the raw tactile frame, "
    "which the recording keeps only as float32 taxels of the unchecked frame",
    "bodex": "it has no estimator or allocator (it holds a squeeze pose)",
}
"""Methods whose blocks cannot be replayed faithfully from a recording, and why."""

REPLAYABLE = tuple(m for m in METHODS if m not in NOT_REPLAYABLE)
"""Methods whose estimator and allocator read only the recorded contacts and acceleration."""


class WhatIfError(ValueError):
    """A what-if that cannot run (a method that cannot be replayed, a bad preset); the
    message says why and what would do."""


def check_method(name: str) -> str:
    """`name` if its blocks can be replayed; WhatIfError naming the valid ones otherwise."""
    if name in NOT_REPLAYABLE:
        raise WhatIfError(
            f"method {name!r} cannot be replayed: {NOT_REPLAYABLE[name]}; replayable methods: "
            f"{', '.join(REPLAYABLE)}"
        )
    if name not in COMPOSITIONS:
        raise WhatIfError(f"unknown method {name!r}; replayable methods: {', '.join(REPLAYABLE)}")
    return name


@dataclass(frozen=True)
class ReplayTrace:
    """What a method's blocks answered at each recorded tick (n ticks).

    method: the method replayed ("" where it changed along the recording: see
    `methods`); stepped (n,) bool: the blocks stepped (a transport tick); targets (n, 4, 3)
    [N] world, zeros where none; has_target (n, 4) bool; mu (n,), mass (n,) [kg],
    gravity (n, 3) [N] the estimates (NaN where not stepped); status (n,) the allocator's;
    held (n,) bool: it failed and the last good targets were held; reused_estimates: the
    recorded estimates stood in for the estimator (see `replay`); wall_s [s] replay time.
    """

    methods: tuple[str, ...]
    stepped: np.ndarray
    targets: np.ndarray
    has_target: np.ndarray
    mu: np.ndarray
    mass: np.ndarray
    gravity: np.ndarray
    status: tuple[str, ...]
    held: np.ndarray
    reused_estimates: bool
    wall_s: float


class BlockReplay:
    """One method's estimator and allocator, stepped by hand (see module doc)."""

    BLOCKS = ("estimator", "allocator")
    """The blocks replayed (the tracker is left out: module doc)."""

    def __init__(self, method: str, params: ControllerParams):
        self.composition = COMPOSITIONS[check_method(method)]
        self.params = params
        self.estimator = self.composition.build("estimator", params, None, None)
        self.allocator = self.composition.build("allocator", params, None, None)
        self.last_targets: dict[str, np.ndarray] = {}

    def reset(self) -> None:
        """A new grasp (`GraspMethod.begin`)."""
        self.estimator.reset()
        self.allocator.reset()
        self.last_targets = {}

    def update_params(self, params: ControllerParams) -> None:
        """As `GraspMethod.update_params`, for the two blocks replayed."""
        changed = params.changed_blocks(self.params)
        self.params = params
        for block in self.BLOCKS:
            old = getattr(self, block)
            setattr(self, block, rebuilt(self.composition, block, old, changed, params,
                                         None, None))

    def step(self, obs, dt: float, estimate: Estimate | None = None):
        """(estimate, targets {finger: (3,) N}, status, held) for one transport tick;
        `estimate` given: the estimator is not stepped and this estimate is used."""
        if estimate is None:
            estimate = self.estimator.observe(obs)
        step = allocate_or_hold(self.allocator, obs, estimate, dt, self.last_targets)
        if step.fresh:
            self.last_targets = step.targets
        return estimate, step.targets, step.status, step.held


UNRECORDED_ESTIMATES = ("reflex", "external_load", "friction_probe", "friction_press")
"""`RobustParams` switches under which the improved method's estimate carries parts the
recording does not keep (the slip reflex's slip_all, the external load, the probe's mu_plan,
the press's `pressing`;
the allocator reads them): the recorded mu~, m~ and G~ cannot then stand in for the
estimator."""


def _estimate_recorded(name: str, params: ControllerParams) -> bool:
    """Whether the recording keeps every part of method `name`'s estimate that its allocator
    reads, with `params` (mu~, m~ and G~ are recorded; see UNRECORDED_ESTIMATES)."""
    if "robust" not in COMPOSITIONS[name].reads("estimator"):
        return True
    return not any(getattr(params.robust, switch) for switch in UNRECORDED_ESTIMATES)


def estimates_unchanged(
    stream: ObservationStream, params: ControllerParams | None, method: str | None
) -> bool:
    """Whether the replayed estimator would see what the recorded one saw with the same
    parameters at every tick (the same method, no change to a block it reads): open loop,
    it would then give the recorded estimates exactly, and those can stand in for it where
    the recording keeps all of them (`_estimate_recorded`)."""
    if method is not None and any(m != method for m in stream.method):
        return False
    recorded_params = {id(p): p for p in stream.params}.values()
    for name in set(stream.method):
        if not all(_estimate_recorded(name, p) for p in recorded_params):
            return False
    if params is None:
        return True
    for name in set(stream.method):
        reads = COMPOSITIONS[name].reads("estimator")
        for recorded in recorded_params:
            if any(getattr(recorded, b) != getattr(params, b) for b in reads):
                return False
    return True


def _transport_ticks(stream: ObservationStream, params, methods):
    """Yield (k, blocks, dt) for every transport tick, the blocks kept as the loop keeps
    them: built per method, rebuilt where the parameters change, reset at each new grasp."""
    blocks: BlockReplay | None = None
    last_time: float | None = None
    for k in range(len(stream)):
        stage = stream.control_stage[k]
        tick_params = params if params is not None else stream.params[k]
        if blocks is None or blocks.composition.name != methods[k]:
            blocks = BlockReplay(methods[k], tick_params)
        elif tick_params is not blocks.params and tick_params != blocks.params:
            blocks.update_params(tick_params)
        if stage in GRASP_STAGES:
            blocks.reset()
            last_time = None
            continue
        if stage not in TRANSPORT_STAGES:
            continue
        t = float(stream.times[k])
        dt = DEFAULT_DT if last_time is None else max(t - last_time, 1e-3)
        last_time = t
        yield k, blocks, dt


def estimate_pass(stream: ObservationStream, params=None, methods=None, send=None):
    """The estimator blocks alone over `stream` (they never read the allocator's answers):
    {k: Estimate} for every transport tick. send: a callable given each chunk of
    CHUNK_TICKS (k, Estimate) pairs as they are computed (then {} is returned)."""
    methods = tuple(stream.method) if methods is None else methods
    estimates: dict[int, Estimate] = {}
    chunk: list[tuple[int, Estimate]] = []
    for k, blocks, _ in _transport_ticks(stream, params, methods):
        estimate = blocks.estimator.observe(stream.observation(k))
        if send is None:
            estimates[k] = estimate
            continue
        chunk.append((k, estimate))
        if len(chunk) >= CHUNK_TICKS:
            send(chunk)
            chunk = []
    if send is not None:
        send(chunk)
        send(None)
    return estimates


CHUNK_TICKS = 100
"""Ticks of estimates a forked estimator pass sends at once."""

CHUNK_TIMEOUT = 10.0
"""[s] longest wait for the next chunk of a forked estimator pass before it is run here."""

PARALLEL_MIN_TICKS = 300
"""Fewer transport ticks than this replay in one process (a fork would cost more)."""


class _ForkedEstimates:
    """The estimator pass run in a forked process while this one replays the allocator:
    estimates[k] waits for the chunk that holds tick k (module doc of `replay`). If the child
    fails, ends early or sends nothing for CHUNK_TIMEOUT, the pass is run here instead (the
    same numbers; an error of the estimator itself is then raised here)."""

    def __init__(self, stream, params, methods) -> None:
        self._args = (stream, params, methods)
        context = multiprocessing.get_context("fork")
        # objects that exist now are left out of this process's garbage collections while the
        # child runs: a collection writes to every object it visits, and each page written
        # after the fork is copied (copy on write), at this process's cost
        gc.freeze()
        try:
            self._conn, child = context.Pipe(duplex=False)
            self._process = context.Process(
                target=_estimate_child, args=(child, *self._args), daemon=True
            )
            self._process.start()
        except BaseException:
            gc.unfreeze()
            raise
        child.close()
        self._have: dict[int, Estimate] = {}
        self._done = False
        self._inline: dict[int, Estimate] | None = None

    def __getitem__(self, k: int) -> Estimate:
        if self._inline is not None:
            return self._inline[k]
        while k not in self._have and not self._done:
            try:
                chunk = self._conn.recv() if self._conn.poll(CHUNK_TIMEOUT) else "no estimates"
            except (EOFError, OSError):  # the child ended without its estimates
                chunk = "ended"
            if chunk is None:
                self._done = True
            elif isinstance(chunk, str):  # the child failed or hangs: the pass runs here
                self.close()
                self._inline = estimate_pass(*self._args)
                return self._inline[k]
            else:
                self._have.update(chunk)
        return self._have.pop(k)

    def close(self) -> None:
        if self._conn.closed:
            return
        gc.unfreeze()
        self._conn.close()
        self._process.join(timeout=1.0)
        if self._process.is_alive():
            self._process.kill()
            self._process.join()


def _estimate_child(conn, stream, params, methods) -> None:
    try:
        estimate_pass(stream, params, methods, send=conn.send)
    except BaseException as exc:  # noqa: BLE001 - the parent then runs the pass itself
        conn.send(f"{type(exc).__name__}: {exc}")
    finally:
        conn.close()


def _can_fork(n_ticks: int) -> bool:
    return (
        n_ticks >= PARALLEL_MIN_TICKS
        and (os.cpu_count() or 1) >= 2
        and "fork" in multiprocessing.get_all_start_methods()
    )


def replay(
    stream: ObservationStream,
    params: ControllerParams | None = None,
    method: str | None = None,
    reuse_estimates: bool | None = None,
    parallel: bool | None = None,
) -> ReplayTrace:
    """Rerun the blocks on `stream`: with `params` throughout (None: the recorded ones,
    changes included) and `method`'s blocks (None: the recorded method).

    reuse_estimates: use the recorded estimates instead of stepping the estimator (exact
    when `estimates_unchanged`, and about twice as fast); None: whenever that holds.
    parallel: step the estimator in a forked process while this one steps the allocator
    (the estimator never reads the allocator's answers, so the numbers are the same; two
    cores then take the estimator's time off the replay); None: where a fork is available,
    there are two cores and the recording is long enough to pay for it."""
    t0 = time.perf_counter()
    if reuse_estimates is None:
        reuse_estimates = estimates_unchanged(stream, params, method)
    n = len(stream)
    targets, has_target = np.zeros((n, len(FINGERS), 3)), np.zeros((n, len(FINGERS)), bool)
    mu, mass, gravity = np.full(n, np.nan), np.full(n, np.nan), np.full((n, 3), np.nan)
    status, held, stepped = [""] * n, np.zeros(n, bool), np.zeros(n, bool)
    methods = tuple(method or m for m in stream.method)
    for name in set(methods):
        check_method(name)
    given = None
    if not reuse_estimates:
        if parallel if parallel is not None else _can_fork(int(stream.stepped.sum())):
            given = _ForkedEstimates(stream, params, methods)
        else:
            given = estimate_pass(stream, params, methods)
    try:
        for k, blocks, dt in _transport_ticks(stream, params, methods):
            if given is None:
                estimate = Estimate(stream.mu_est[k], stream.mass_est[k], stream.gravity_est[k])
            else:
                estimate = given[k]
            estimate, answer, status[k], held[k] = blocks.step(stream.observation(k), dt, estimate)
            stepped[k] = True
            mu[k], mass[k], gravity[k] = estimate.mu, estimate.mass, estimate.gravity_support
            for finger, force in answer.items():
                i = FINGERS.index(finger)
                targets[k, i], has_target[k, i] = force, True
    finally:
        if isinstance(given, _ForkedEstimates):
            given.close()
    return ReplayTrace(
        methods, stepped, targets, has_target, mu, mass, gravity, tuple(status), held,
        bool(reuse_estimates), time.perf_counter() - t0,
    )
