"""A :class:`~taichi_flutter.runs.spec.RunSpec` resolved against its model (:func:`prepare`): the structural
system, the initial state, the modes behind the perturbations and damping ratios, each case's Rayleigh
coefficients and perturbation, the RF model. Both drivers start from a :class:`Batch`; nothing here
compiles a kernel. The stability bound of a batch (:func:`stability_of`) and the one rule for the state
bounds (:func:`state_bounds`) live here too."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from taichi_flutter.errors import UserError
from taichi_flutter.runs.modes import ModeBook
from taichi_flutter.runs.recorders import default_recorders, deck_nodes
from taichi_flutter.runs.spec import DEFAULT_DAMPING_MODES, RunSpec

OMEGA_BOUND = 1e4
"""rad/s: an angular velocity above this stops a case (both integrators)."""
_DOF_NAMES = ("ux", "uy", "uz", "rx", "ry", "rz")


@dataclass(frozen=True)
class ResolvedPerturbation:
    """A perturbation resolved against the modes: mode index (0-based), the scaled DOF at node index
    ``node`` (user id ``node_id``), the mode's label and a one-line description."""

    mode: int
    amplitude: float
    unit: str
    kind: str
    dof: str
    node: int
    node_id: int
    label: str
    description: str

    @property
    def mode_dof(self) -> tuple:
        return (self.node, self.dof)

    def shape(self, book: ModeBook) -> np.ndarray:
        """(N, 6) mode shape normalised to 1 at (node, dof) (``ExplicitSolver.initial_state``'s scaling)."""
        phi = book.res.shapes[self.mode]
        return phi / float(phi[self.node, _DOF_NAMES.index(self.dof)])

    def initial_motion(self, book: ModeBook) -> tuple:
        """(displacement, velocity) (N, 6) of this perturbation (one of them None) for the implicit solver."""
        phi = self.shape(book)
        if self.kind == "velocity":
            return None, self.amplitude * float(book.res.omega[self.mode]) * phi
        return self.amplitude * phi, None


@dataclass
class Batch:
    """What both drivers take from a spec and its model."""

    spec: RunSpec
    model: object
    system: object
    load_case: str | None
    initial: object          # StructuralState (slaves placed)
    f_dead: np.ndarray
    book: ModeBook
    damp_modes: list | None  # mode indices of the damping ratios
    damping_frequencies: tuple | None  # (omega_1, omega_2) rad/s of damp_modes (the low-pass correction's)
    deck: np.ndarray | None
    perturbations: list      # (C,) ResolvedPerturbation or None
    alpha: np.ndarray        # (C,) 1/s
    beta: np.ndarray         # (C,) s
    rf: object | None
    version: str

    @property
    def n_cases(self) -> int:
        return len(self.spec.cases)

    @property
    def recorder_specs(self) -> list:
        return list(self.spec.recorders) or default_recorders(self.model)

    def speeds(self) -> np.ndarray:
        """(C,) mean wind speeds (m/s; NaN without wind)."""
        return np.array([np.nan if c.wind_speed is None else c.wind_speed for c in self.spec.cases], dtype=float)

    def tracker_start(self) -> np.ndarray:
        """(C,) initial amplitude of the RF amplitude tracker: the case's torsional perturbation amplitude for
        an RF model with torsion levels, 0 otherwise."""
        if self.rf is None or self.rf.amplitude_dof != "alpha":
            return np.zeros(self.n_cases)
        return np.array([p.amplitude if p is not None and p.unit == "rad" else 0.0 for p in self.perturbations])


def state_bounds(model) -> tuple[float, float]:
    """(displacement bound m, angular-velocity bound rad/s) beyond which a case stops: 10 x the model's extent
    (at least 10 m) and :data:`OMEGA_BOUND` (both integrators)."""
    extent = float(np.ptp(model.coords, axis=0).max()) if model.n_nodes > 1 else 1.0
    return 10.0 * max(extent, 1.0), OMEGA_BOUND


def n_steps_of(spec, dt: float) -> int:
    """Steps of the batch at time step ``dt``: round(duration / dt), at least one (UserError)."""
    n = int(round(spec.duration / dt))
    if n < 1:
        raise UserError(f"{spec.where('duration', spec.duration)}: shorter than one time step ({dt:.4g} s)")
    return n


def stability_of(system, state, geometry: str, f_dead, alpha, beta, damping_model: str | None = None,
                 frequencies=None):
    """The explicit stability bound (:func:`taichi_flutter.time.explicit_stability.stability_bound`) of cases
    with Rayleigh coefficients ``alpha``, ``beta`` (C,) about ``state``: ``dt_auto``, ``dt_limit``, ...
    ``damping_model``: the solver's (None: its default) and ``frequencies``: the two Rayleigh frequencies
    (rad/s) the solver is given, which decide how much ``beta K`` shrinks the step
    (:func:`taichi_flutter.fem.damping.kernel_damping`, as the solver applies it). The stiffness is the
    geometry's initial tangent (:meth:`StructuralSystem.initial_tangent`)."""
    from taichi_flutter.fem.damping import DEFAULT_DAMPING_MODEL, kernel_damping
    from taichi_flutter.time.explicit_stability import stability_bound

    K = system.initial_tangent(state, geometry, f_ext=f_dead)
    kd = kernel_damping(alpha, beta, damping_model or DEFAULT_DAMPING_MODEL, frequencies=frequencies)
    return stability_bound(system, kd.alpha, kd.beta, K=K, M=system.mass_matrix(state), damping_model=kd.model,
                           cutoff=kd.cutoff)


def default_load_case(model) -> str | None:
    """``dead`` where the model has that load case and a saved initial state (in equilibrium with it)."""
    return "dead" if ("dead" in model.load_cases and model.initial_displacement is not None) else None


def prepare(spec: RunSpec, modes=None) -> Batch:
    """Load the model (and RF), start the backend, resolve modes, damping and perturbations (UserError).
    ``modes``: a ModalResult computed elsewhere to resolve mode names and shapes in (default: the batch's
    own, :class:`~taichi_flutter.runs.modes.ModeBook`)."""
    from taichi_flutter import __version__, backend
    from taichi_flutter.fem.damping import rayleigh_coefficients
    from taichi_flutter.fem.state import StructuralState
    from taichi_flutter.fem.system import StructuralSystem
    from taichi_flutter.model import load_model
    from taichi_flutter.model.validation import check_dynamic_mass

    w = spec.where
    model = load_model(spec.model)
    check_dynamic_mass(model)  # a time integration divides by the nodal masses
    try:
        ti = backend.init(spec.arch)
    except Exception as exc:  # noqa: BLE001
        raise UserError(f"{w('arch', spec.arch)}: cannot start the Taichi backend ({exc})") from None
    if spec.arch == "cuda":
        from taichi.lang import impl

        if impl.current_cfg().arch != ti.cuda:  # Taichi falls back to the CPU with a warning only
            raise UserError(f"{w('arch', 'cuda')}: no CUDA device here (Taichi fell back to the CPU); use cpu")
    rf = _load_rf(spec, model)
    system = StructuralSystem(model)
    load_case = spec.load_case
    if load_case is None:
        load_case = default_load_case(model)
    elif load_case not in model.load_cases:
        raise UserError(f"{w('load_case', load_case)}: no such load case (defined: "
                        f"{', '.join(model.load_cases) or 'none'})")
    initial = StructuralState.initial(model)
    system.dofs.place_slaves(initial)
    f_dead = system.external_force(load_case)
    book = (ModeBook(system, initial, spec.geometry, f_dead if load_case else None, spec.modes) if modes is None
            else ModeBook.fixed(system, initial, modes))

    cases = spec.cases
    needs_modes = spec.damping_modes is not None or any(c.damping_ratio and c.rayleigh_alpha is None for c in cases)
    damp_modes, ab, freqs = None, {}, None
    if needs_modes:
        names = spec.damping_modes or DEFAULT_DAMPING_MODES
        opt = w("damping_modes", ",".join(names)) if spec.damping_modes else f"{w('damping_modes')} " \
            f"{','.join(names)} (default)"
        damp_modes = [book.resolve(nm, opt) for nm in names]
        w1, w2 = (float(book.res.omega[j]) for j in damp_modes)
        freqs = (w1, w2)
        for x in sorted({c.damping_ratio for c in cases if c.damping_ratio is not None and c.rayleigh_alpha is None}):
            try:
                ab[x] = rayleigh_coefficients(w1, w2, x, x)
            except ValueError as exc:
                raise UserError(f"{opt}: {exc}") from None
    alpha = np.array([c.rayleigh_alpha if c.rayleigh_alpha is not None else ab.get(c.damping_ratio, (0.0, 0.0))[0]
                      for c in cases], dtype=float)
    beta = np.array([c.rayleigh_beta if c.rayleigh_beta is not None else ab.get(c.damping_ratio, (0.0, 0.0))[1]
                     for c in cases], dtype=float)

    deck = deck_nodes(model)
    resolved, memo = [], {}
    for i, c in enumerate(cases):
        p = c.perturbation
        if p is not None and p not in memo:
            memo[p] = _resolve(p, spec.where_perturbation(p, i), book, model, deck)
        resolved.append(None if p is None else memo[p])
    return Batch(spec=spec, model=model, system=system, load_case=load_case, initial=initial, f_dead=f_dead,
                 book=book, damp_modes=damp_modes, damping_frequencies=freqs, deck=deck, perturbations=resolved,
                 alpha=alpha, beta=beta, rf=rf, version=__version__)


def _load_rf(spec: RunSpec, model):
    if spec.wind is None:
        return None
    from taichi_flutter.aero.rational_function import load_rf_toml

    wd = spec.wind
    where = spec.where("wind.rf", wd.rf)
    try:
        rf = load_rf_toml(wd.rf)
    except ValueError as exc:
        raise UserError(f"{where}: {exc}") from None
    if wd.frozen_amplitude is not None:
        want = "rad" if rf.amplitude_dof == "alpha" else "m"
        if wd.frozen_amplitude_unit != want:
            raise UserError(f"{spec.where('wind.frozen_amplitude', wd.frozen_amplitude)} "
                            f"({wd.frozen_amplitude_unit}): give the amplitude in "
                            f"{'deg or rad' if want == 'rad' else 'm or mm'} (the RF levels are amplitudes of "
                            f"{rf.amplitude_dof})")
    if "deck" not in model.groups:
        raise UserError(f"{where}: the model has no 'deck' node group (the self-excited forces act on it)")
    return rf


def _resolve(p, where: str, book: ModeBook, model, deck) -> ResolvedPerturbation:
    ids = {int(n): i for i, n in enumerate(model.node_ids)}
    j = book.resolve(p.mode, where)
    phi = book.res.shapes[j]
    cand = deck if deck is not None else np.arange(model.n_nodes)
    if p.dof is None:
        names = ("ux", "uy", "uz") if p.unit == "m" else ("rx", "ry", "rz")
        mags = [np.abs(phi[cand, _DOF_NAMES.index(n)]).max() for n in names]
        dof = names[int(np.argmax(mags))]
    else:
        dof = p.dof
    col = _DOF_NAMES.index(dof)
    if p.node_id is None:
        node = int(cand[np.argmax(np.abs(phi[cand, col]))])
    else:
        if p.node_id not in ids:
            raise UserError(f"{where}: node={p.node_id}: no node with this id")
        node = ids[p.node_id]
    node_id = int(model.node_ids[node])
    if abs(phi[node, col]) <= 1e-9 * np.abs(phi).max():
        raise UserError(f"{where}: {book.describe(j)} has no {dof} at node {node_id}: cannot scale the amplitude "
                        f"there (give another dof= or node=)")
    shown = f"{np.degrees(p.amplitude):.6g} deg" if p.unit == "rad" else f"{p.amplitude:.6g} m"
    label = book.labels[j] if j < len(book.labels) else ""
    return ResolvedPerturbation(j, float(p.amplitude), p.unit, p.kind, dof, node, node_id, label or "",
                                f"{book.describe(j)} {p.kind} {dof} = {shown} at node {node_id}")
