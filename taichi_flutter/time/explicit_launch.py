"""Launch kernels of the explicit solver, one per layout (``docs/explicit-solver.md``, "Performance
layout"): ``blocks`` (a thread per case block, the time loop inside), ``cooperative`` (all threads share
each step's elements and nodes through a work counter) and ``parallel`` (one launch per step: the GPU).
They run the same per-element and per-node functions of a geometry (:class:`GeometryKernels`) and the
recording, so the layouts give bitwise equal results.
"""

from dataclasses import dataclass
from typing import Callable, Optional

from .. import backend  # noqa: F401  (sets TI_SKIP_VERSION_CHECK before taichi is imported)
import taichi as ti

from .explicit_node_ops import NO_FAILURE, NodeOps

PAD = 512
"""Iterations of the padded outer loop per case block (the CPU backend's parallel chunk size)."""

LAYOUTS = ("blocks", "cooperative", "parallel")
"""``blocks``: one thread per case block, the time loop inside (CPU, n_blocks >= threads);
``cooperative``: one launch per chunk, all threads share the elements and nodes of every step through a
work counter (CPU, fewer blocks than threads); ``parallel``: one launch per step, loops over blocks x
elements and blocks x nodes (GPU). Same item functions, same arithmetic: bitwise equal results."""

CHUNKS_PER_THREAD = 4
"""Cooperative layout: work items per thread and phase (elements, nodes) of a step (load balance)."""


@dataclass(frozen=True)
class GeometryKernels:
    """What a geometry gives the launch kernels (``ti.func`` s over one program's fields)."""

    node_velocity: Callable  # (b, n, t, dt, h, alpha, beta, kappa, alive): first (or only) node pass
    node_position: Optional[Callable]  # (b, n, t, dt): second node pass (constant stiffness), or None
    nodes: Callable  # (b, step, t, dt, h, alpha, beta, kappa): every node of block b, one step
    reset_dead: Callable  # (b): lanes that failed back to the initial state
    beam_element: Optional[Callable]  # (b, e): element pass (large deformation), or None
    truss_element: Optional[Callable]  # (b, t)
    elements: Optional[Callable]  # (b): every element of block b
    residual: Optional[Callable]  # kernel: static residual and damping memory (large deformation), or None
    node_rate: Optional[Callable] = None  # (b, n): per-node part of the element phase (K_0 v), or None


@dataclass(frozen=True)
class Launches:
    """The kernels the solver launches."""

    advance: Optional[Callable]  # (n_steps, dt, t0, step0, first, chunk0, record_end); None for ``parallel``
    step_parallel: Callable  # (s, dt, t0, step0, first, chunk0)
    record_now: Callable  # (step, chunk0, lag)


# long function: a namespace of short ti.funcs (closures over one program's fields and compile-time
# options, the way a Taichi func is specialised per model), not one long procedure
def launch_kernels(prog, ops: NodeOps, geometry: GeometryKernels, record: Callable) -> Launches:
    """The launch kernels of ``prog`` (an ``ExplicitProgram``) for its layout."""
    W, B, N, E, T = prog.W, prog.B, prog.N, prog.E, prog.T
    linear, recorders = prog.linear, prog.recorders
    energy = prog.energy_every > 0
    nodes, reset, node_velocity = geometry.nodes, geometry.reset_dead, geometry.node_velocity
    elements, beam_element, truss_element = geometry.elements, geometry.beam_element, geometry.truss_element
    node_linear_position = geometry.node_position
    node_rate = geometry.node_rate
    has_rate = node_rate is not None

    @ti.func
    def settle(b, step):
        """After the node pass of a step: lanes marked by :func:`check` are stopped (``fail_step``,
        ``fail_node``), reset to the initial state and frozen."""
        bad = ti.select(prog.fail_cand[b] < NO_FAILURE, 1.0, 0.0) * prog.alive[b]
        if bad.max() > 0.0:
            for i in ti.static(range(W)):
                if bad[i] > 0.0:
                    prog.fail_step[b][i] = step
                    prog.fail_node[b][i] = prog.fail_cand[b][i]
            prog.alive[b] = prog.alive[b] * (1.0 - bad)
            reset(b)
        for i in ti.static(range(W)):
            prog.fail_cand[b][i] = NO_FAILURE

    NT = prog.n_threads
    REC = 1 if len(recorders) > 0 or energy else 0
    EA = 0 if linear else CHUNKS_PER_THREAD * NT  # element items of a step
    NB = CHUNKS_PER_THREAD * NT  # node items of a step (per node pass)
    A_END = REC + EA  # phase A: record + elements; phase N1: nodes (velocity); N2: positions (linear)
    N1_END = A_END + NB
    N2_END = N1_END + (NB if linear else 0)
    P = N2_END + 1  # + settle

    @ti.kernel
    def advance(n_steps: ti.i32, dt: ti.f64, t0: ti.f64, step0: ti.i32, first: ti.i32, chunk0: ti.i32,
                record_end: ti.i32):
        """``blocks`` layout: one thread per case block, the time loop inside."""
        for p in range(B * PAD):
            if p % PAD == 0:
                b = p // PAD
                alpha = prog.alpha[b]
                beta = prog.beta[b]
                kappa = prog.kappa[b]
                for s in range(n_steps):
                    step = step0 + s
                    h = step_fraction(first, s)
                    if ti.static(len(recorders) > 0 or energy):
                        record(b, step, chunk0, dt * (h - 0.5))
                    if ti.static(not linear):
                        elements(b)
                    nodes(b, step, t0 + s * dt, dt, h, alpha, beta, kappa)
                    settle(b, step)
                if ti.static(len(recorders) > 0 or energy):
                    if record_end != 0:
                        record(b, step0 + n_steps, chunk0, dt * (step_fraction(first, n_steps) - 0.5))

    @ti.func
    def step_fraction(first, s):
        """``h`` of step s of a launch: 1/2 for the starting half step of a fresh state, else 1."""
        h = 1.0
        if first != 0 and s == 0:
            h = 0.5
        return h

    @ti.func
    def phase_start(r):
        ps = 0
        if r >= A_END:
            ps = A_END
        if r >= N1_END:
            ps = N1_END
        if r >= N2_END:
            ps = N2_END
        return ps

    @ti.func
    def work_item(r, s, dt, t0, step0, first, chunk0):
        """Item r of step s (cooperative layout): the recorders, a strided share of the elements, of
        the nodes, or the settling of the step."""
        step = step0 + s
        h = step_fraction(first, s)
        t = t0 + s * dt
        if r < REC:
            for b in range(B):
                record(b, step, chunk0, dt * (h - 0.5))
        elif r < A_END:
            if ti.static(not linear):
                c = r - REC
                for b in range(B):
                    for j in range((E - c + EA - 1) // EA):
                        beam_element(b, c + j * EA)
                    for j in range((T - c + EA - 1) // EA):
                        truss_element(b, c + j * EA)
                    if ti.static(has_rate):
                        for j in range((N - c + EA - 1) // EA):
                            node_rate(b, c + j * EA)
        elif r < N1_END:
            c = r - A_END
            for b in range(B):
                alive = prog.alive[b]
                for j in range((N - c + NB - 1) // NB):
                    node_velocity(b, c + j * NB, t, dt, h, prog.alpha[b], prog.beta[b], prog.kappa[b], alive)
        elif r < N2_END:
            if ti.static(linear):
                c = r - N1_END
                for b in range(B):
                    for j in range((N - c + NB - 1) // NB):
                        node_linear_position(b, c + j * NB, t, dt)
        else:
            for b in range(B):
                settle(b, step)

    @ti.kernel
    def advance_cooperative(n_steps: ti.i32, dt: ti.f64, t0: ti.f64, step0: ti.i32, first: ti.i32,
                            chunk0: ti.i32, record_end: ti.i32):
        """``cooperative`` layout: the threads claim the items of every step in order from a counter; an
        item starts when every item of the previous phases is done (a completion counter), so a thread
        that starts late or never only leaves more items to the others (no barrier, no deadlock)."""
        prog.claim[0] = 0
        prog.done[0] = 0
        # padded as in ``advance``: Taichi's CPU runtime runs a loop of a few iterations on one thread,
        # whatever its block_dim (``for tid in range(NT)`` did: measured, one core busy)
        for p in range(NT * PAD):
            if p % PAD == 0:
                total = n_steps * P + record_end * REC
                it = ti.atomic_add(prog.claim[0], 1)
                while it < total:
                    s = it // P
                    r = it % P
                    start = s * P + phase_start(r)
                    while ti.atomic_add(prog.done[0], 0) < start:
                        pass
                    work_item(r, s, dt, t0, step0, first, chunk0)
                    ti.atomic_add(prog.done[0], 1)
                    it = ti.atomic_add(prog.claim[0], 1)

    @ti.kernel
    def step_parallel(s: ti.i32, dt: ti.f64, t0: ti.f64, step0: ti.i32, first: ti.i32, chunk0: ti.i32):
        """``parallel`` layout (GPU): one step, loops over blocks x elements and blocks x nodes."""
        h = step_fraction(first, s)
        if ti.static(len(recorders) > 0 or energy):
            for b in range(B):
                record(b, step0 + s, chunk0, dt * (h - 0.5))
        if ti.static(not linear and E > 0):
            for b, e in ti.ndrange(B, E):
                beam_element(b, e)
        if ti.static(not linear and T > 0):
            for b, t in ti.ndrange(B, T):
                truss_element(b, t)
        if ti.static(has_rate):
            for b, n in ti.ndrange(B, N):
                node_rate(b, n)
        for b, n in ti.ndrange(B, N):
            node_velocity(b, n, t0 + s * dt, dt, h, prog.alpha[b], prog.beta[b], prog.kappa[b], prog.alive[b])
        if ti.static(linear):
            for b, n in ti.ndrange(B, N):
                node_linear_position(b, n, t0 + s * dt, dt)
        for b in range(B):
            settle(b, step0 + s)

    @ti.kernel
    def record_now(step: ti.i32, chunk0: ti.i32, lag: ti.f64):
        for b in range(B):
            record(b, step, chunk0, lag)

    return Launches(advance={"blocks": advance, "cooperative": advance_cooperative}.get(prog.layout),
                    step_parallel=step_parallel, record_now=record_now)
