"""Dead-load form finding of a suspension bridge (the layout of :mod:`taichi_flutter.bridge.layout`).

Goal: cable and hanger unstressed lengths (the prestress) such that under the dead load, with
large-deformation statics, the girder sits at its design elevation, every main cable has its design sag,
and the tower tops carry no unbalanced horizontal cable force.

Method
------
1. *Design state by statics* (exact for the discretised model, with the lumped loads the model's gravity
   load case produces, i.e. half of every element's weight at each end node, on the reference lengths):

   - hanger forces: the girder (stress-free in its design shape) as a continuous beam on rigid supports at
     the hanger stations and the bearings, under its lumped dead weight (structure + secondary dead load,
     plus the lower half of each hanger); the station reaction is split among the cables by their
     ``load_share``;
   - cable profile: the funicular polygon of the hanger forces plus the cable's own lumped weight through
     the saddle and anchorage points: ``z = z_chord - M(x)/H`` with M the simple-beam moment of the loads;
     H of the main span from the design sag at mid-span, ``H = M(x_mid)/f``; the side spans take the same H
     (balanced saddles), which sets their sag;
   - segment tensions ``N = H sqrt(1 + slope^2)``, hanger tensions from step 1; unstressed lengths
     ``L_u = l / (1 + N / EA)``.

2. *Large-deformation statics and corrections*: the model (reference geometry = design geometry) is solved
   under the dead load with the package's Newton solver (one load step). The towers are then pre-cambered
   vertically by their axial shortening (towers are built with this pre-elevation) and the model solved
   again; while errors remain, a Newton step on the unstressed lengths (:func:`_newton_correction`: every
   hanger, and per cable a scale of the main-span and of each side-span segment set) zeros the anchor-point
   elevation errors, the main-span sag errors and the saddles' longitudinal displacements (no unbalanced
   horizontal force on the tower tops), with sensitivities from the tangent at the equilibrium.

The equilibrium of the last solve is the model's ``initial_state``; the report goes to
``metadata.form_finding`` and to the build JSON.
"""

from __future__ import annotations

import time

import numpy as np

from taichi_flutter import backend
from taichi_flutter.bridge.layout import layout_to_model
from taichi_flutter.conventions import GRAVITY
from taichi_flutter.fem.state import StructuralState
from taichi_flutter.fem.static import factorize, solve_static
from taichi_flutter.fem.system import StructuralSystem
from taichi_flutter.model.validation import ModelError


# ------------------------------------------------------------------------------------------------------
# closed-form pieces (no FE): continuous beam, funicular polygon
# ------------------------------------------------------------------------------------------------------
def continuous_beam_reactions(x: np.ndarray, loads: np.ndarray, supported: np.ndarray, EI: float) -> np.ndarray:
    """Support reactions of a straight Euler-Bernoulli beam (nodes at ``x``, nodal vertical loads ``loads``
    positive down, N) on rigid vertical supports at the nodes where ``supported``. Returns (n,) reactions
    (positive up; zero at unsupported nodes). Sum of reactions = sum of loads."""
    import scipy.sparse as sp
    import scipy.sparse.linalg as spla

    n = len(x)
    rows, cols, vals = [], [], []
    for e in range(n - 1):
        le = x[e + 1] - x[e]
        k = EI / le**3 * np.array([[12, 6 * le, -12, 6 * le], [6 * le, 4 * le**2, -6 * le, 2 * le**2],
                                   [-12, -6 * le, 12, -6 * le], [6 * le, 2 * le**2, -6 * le, 4 * le**2]])
        d = [2 * e, 2 * e + 1, 2 * e + 2, 2 * e + 3]
        for a in range(4):
            for b in range(4):
                rows.append(d[a]), cols.append(d[b]), vals.append(k[a, b])
    K = sp.csr_matrix((vals, (rows, cols)), shape=(2 * n, 2 * n))
    F = np.zeros(2 * n)
    F[0::2] = -loads
    free = np.ones(2 * n, dtype=bool)
    free[2 * np.flatnonzero(supported)] = False
    u = np.zeros(2 * n)
    u[free] = spla.spsolve(K[free][:, free].tocsc(), F[free])
    r = K @ u - F
    out = np.zeros(n)
    out[supported] = r[0::2][supported]
    return out


def simple_beam_moment(x: np.ndarray, P: np.ndarray, xa: float, xb: float, xq) -> np.ndarray:
    """Bending moment at ``xq`` of a simple beam on supports ``xa`` < ``xb`` under point loads ``P`` (down)
    at ``x`` (sagging positive)."""
    xq = np.atleast_1d(np.asarray(xq, dtype=float))
    Ra = float(np.sum(P * (xb - x)) / (xb - xa))
    M = Ra * (xq - xa)
    for xj, pj in zip(x, P):
        M -= pj * np.clip(xq - xj, 0.0, None)
    return M


def _lumped_z_loads(layout, X):
    """Vertical gravity loads (N, positive down) per node from the elements, as ``fem.mass.lumped_mass``
    lumps them: half of each element's mass (on its reference length) at each end."""
    p = layout.params
    W = np.zeros(len(X))
    for t in layout.trusses:
        a, b = t["nodes"]
        half = 0.5 * t["m"] * np.linalg.norm(X[b] - X[a]) * GRAVITY
        W[a] += half
        W[b] += half
    mg = p.girder.mass_per_length + p.girder_secondary_dead_load
    for n1, n2, sec, _ in layout.beams:
        if sec != "girder":
            continue
        half = 0.5 * mg * np.linalg.norm(X[n2] - X[n1]) * GRAVITY
        W[n1] += half
        W[n2] += half
    return W


def design_state(layout):
    """Step 1 of the method: design geometry (cable profiles) and element tensions by statics.

    Returns dict with ``X`` (N, 3) design positions, ``N`` (T,) truss tensions, ``Lu`` (T,), ``H`` per cable,
    ``station_reactions``, ``deck_weight``, ``W`` nodal loads.
    """
    p = layout.params
    X = layout.coords.copy()
    deck = layout.deck
    x_deck = X[deck, 0]
    supported = np.zeros(len(deck), dtype=bool)
    pos = {int(n): k for k, n in enumerate(deck)}
    for stn in layout.stations:
        supported[pos[stn["spine"]]] = True
    for n in layout.deck_support:
        supported[pos[int(n)]] = True
    is_station = np.zeros(len(deck), dtype=bool)
    for stn in layout.stations:
        is_station[pos[stn["spine"]]] = True
    EI = p.girder.E * p.girder.Iy
    ncab = len(p.cables)
    H = np.zeros(ncab)
    N = np.zeros(len(layout.trusses))
    z_saddle = p.tower_top + p.saddle_height
    for it in range(50):
        W = _lumped_z_loads(layout, X)
        # spine loads: girder lumps + hanger lower halves at the anchor points (carried through the links)
        Wd = W[deck].copy()
        for stn in layout.stations:
            Wd[pos[stn["spine"]]] += sum(W[a] for a in stn["anchors"])
        R = continuous_beam_reactions(x_deck, Wd, supported, EI)
        Xold = X.copy()
        for stn in layout.stations:
            Rk = R[pos[stn["spine"]]]
            for ci, h in enumerate(stn["hangers"]):
                N[h] = p.cables[ci].load_share * Rk
        for ci, c in enumerate(p.cables):
            path = layout.cable_paths[ci]
            loads = W[path].copy()
            for stn in layout.stations:
                cn, h = stn["cable_nodes"][ci], stn["hangers"][ci]
                k = int(np.flatnonzero(path == cn)[0])
                loads[k] += N[h]
            xs = X[path, 0]
            ends = [0, int(np.flatnonzero(path == layout.saddles[(0, ci)])[0]),
                    int(np.flatnonzero(path == layout.saddles[(1, ci)])[0]), len(path) - 1]
            zs = X[path, 2].copy()
            zs[ends[0]], zs[ends[3]] = p.anchorage_elevation
            zs[ends[1]] = zs[ends[2]] = z_saddle
            # main span: H from the sag at mid-span
            a, b = ends[1], ends[2]
            inner = np.arange(a + 1, b)
            xa, xb = xs[a], xs[b]
            f = c.sag_ratio * p.main_span
            Hc = float(simple_beam_moment(xs[inner], loads[inner], xa, xb, 0.5 * (xa + xb))[0]) / f
            H[ci] = Hc
            for (a, b) in ((ends[0], ends[1]), (ends[1], ends[2]), (ends[2], ends[3])):
                inner = np.arange(a + 1, b)
                if len(inner) == 0:
                    continue
                M = simple_beam_moment(xs[inner], loads[inner], xs[a], xs[b], xs[inner])
                zc = zs[a] + (zs[b] - zs[a]) * (xs[inner] - xs[a]) / (xs[b] - xs[a])
                zs[inner] = zc - M / Hc
            X[path, 2] = zs
            segs = layout.cable_seg[ci]
            slope = np.diff(zs) / np.diff(xs)
            N[segs] = Hc * np.sqrt(1.0 + slope**2)
        if np.abs(X - Xold).max() < 1e-10 and it > 0:
            break
    # hanger lengths and checks
    deck_weight = float(Wd.sum())
    for stn in layout.stations:
        for ci, (cn, an) in enumerate(zip(stn["cable_nodes"], stn["anchors"])):
            lh = X[cn, 2] - X[an, 2]
            if lh < p.hanger_min_length:
                key = (f"cables[{ci}].sag_ratio" if abs(stn["x"]) <= p.main_span / 2
                       else "anchorages.elevation")
                raise ModelError(p.source, key, f"the hanger of cable {p.cables[ci].name!r} at x = {stn['x']:.2f} m "
                                 f"would be {lh:.3f} m long (< hangers.min_length = {p.hanger_min_length:g} m): the "
                                 "cable profile does not clear the girder there")
            tower_h = z_saddle - p.tower_base
            if lh > tower_h:
                raise ModelError(p.source, "towers.top_elevation", f"hanger at x = {stn['x']:.2f} m would be {lh:.1f} m "
                                 f"long, longer than the tower ({tower_h:.1f} m)")
    for ci in range(ncab):
        path = layout.cable_paths[ci]
        zs = X[path, 2]
        if np.any(zs[1:-1] < p.tower_base):
            raise ModelError(p.source, f"cables[{ci}]", "the cable profile dips below the tower base "
                             "(check anchorages.elevation and the sag)")
    T = layout.trusses
    l = np.array([np.linalg.norm(X[t["nodes"][1]] - X[t["nodes"][0]]) for t in T])
    EA = np.array([t["E"] * t["A"] for t in T])
    if np.any(N <= 0):
        raise ModelError(p.source, "cables", "form finding found a non-positive cable or hanger tension")
    Lu = l / (1.0 + N / EA)
    station_R = np.array([R[pos[stn["spine"]]] for stn in layout.stations])
    return {"X": X, "N": N, "Lu": Lu, "H": H, "station_reactions": station_R, "deck_weight": deck_weight,
            "W": W, "bearing_reaction": float(deck_weight - station_R.sum())}


# ------------------------------------------------------------------------------------------------------
# FE measurements
# ------------------------------------------------------------------------------------------------------
def _sag(xc, path, ends, L_mid):
    """Sag of the main span at ``L_mid``: chord elevation between the saddles minus the cable elevation there
    (cable polygon interpolated at x = L_mid from the current node positions)."""
    a, b = ends
    xs, zs = xc[path[a:b + 1], 0], xc[path[a:b + 1], 2]
    z_mid = float(np.interp(L_mid, xs, zs))
    z_chord = zs[0] + (zs[-1] - zs[0]) * (L_mid - xs[0]) / (xs[-1] - xs[0])
    return z_chord - z_mid


def measure(layout, design, coords, state, truss_N):
    """Errors of an equilibrium state against the design."""
    p = layout.params
    X = design["X"]
    x = coords + state.u
    out = {}
    anchors = np.array(layout.groups["hanger_anchors"])
    out["girder_dz"] = x[layout.deck, 2] - X[layout.deck, 2]
    out["anchor_dz"] = x[anchors, 2] - X[anchors, 2]
    sag_err, sag_act, unb, H_fe = [], [], {}, []
    for ci, c in enumerate(p.cables):
        path = layout.cable_paths[ci]
        sl = int(np.flatnonzero(path == layout.saddles[(0, ci)])[0])
        sr = int(np.flatnonzero(path == layout.saddles[(1, ci)])[0])
        f = _sag(x, path, (sl, sr), 0.0)
        sag_act.append(f)
        sag_err.append(f - c.sag_ratio * p.main_span)
        segs = layout.cable_seg[ci]
        for t, si in ((0, sl), (1, sr)):
            Fx = 0.0
            for k in (si - 1, si):  # segment k joins path[k], path[k+1]
                a, b = path[k], path[k + 1]
                other = b if a == path[si] else a
                e = x[other] - x[path[si]]
                e /= np.linalg.norm(e)
                Fx += truss_N[segs[k]] * e[0]
            unb[(t, ci)] = Fx
        mid = sl + (sr - sl) // 2
        a, b = path[mid], path[mid + 1]
        e = x[b] - x[a]
        H_fe.append(float(truss_N[segs[mid]] * abs(e[0]) / np.linalg.norm(e)))
    out["sag"] = np.array(sag_act)
    out["sag_error"] = np.array(sag_err)
    out["unbalance"] = unb
    out["H"] = np.array(H_fe)
    # what each tower top carries: the sum over the cables on that leg
    leg_unb = {}
    for (t, ci), Fx in unb.items():
        sgn = 1 if p.cables[ci].y > 0 else -1
        leg_unb[(t, sgn)] = leg_unb.get((t, sgn), 0.0) + Fx
    out["leg_unbalance"] = leg_unb
    out["tower_top_u"] = {k: (x[n] - X[n]).tolist() for k, n in layout.leg_tops.items()}
    hangers = np.array([k for k, t in enumerate(layout.trusses) if t["kind"] == "hanger"])
    ez = []
    for k in hangers:
        a, b = layout.trusses[k]["nodes"]
        d = x[a] - x[b]
        ez.append(d[2] / np.linalg.norm(d))
    out["hanger_vertical_sum"] = float(np.sum(truss_N[hangers] * np.array(ez)))
    return out


# ------------------------------------------------------------------------------------------------------
# driver
# ------------------------------------------------------------------------------------------------------
def form_find(layout, run_fe: bool = True, log=None):
    """Form-find the layout; returns ``(model, report)`` (see module docstring)."""
    p = layout.params
    ff = p.form_finding
    say = log or (lambda msg: None)
    t0 = time.perf_counter()
    design = design_state(layout)
    X = design["X"]
    layout.coords = X.copy()
    Lu = design["Lu"].copy()
    coords = X.copy()
    T = layout.trusses
    kind = np.array([t["kind"] for t in T])
    hanger_of_anchor = {}
    for stn in layout.stations:
        for an, h in zip(stn["anchors"], stn["hangers"]):
            hanger_of_anchor[an] = h
    tower_like = np.array(sorted(set(int(n) for n in layout.tower_nodes) | set(int(v) for v in layout.saddles.values())))
    say(f"design state: H = {', '.join(f'{h / 1e6:.2f}' for h in design['H'])} MN, deck weight "
        f"{design['deck_weight'] / 1e6:.2f} MN ({time.perf_counter() - t0:.2f} s)")

    report = {"method": "funicular design state + large-deformation Newton corrections (docs/bridge-builder.md)"}
    history = []
    model = None
    if not run_fe:
        model = layout_to_model(layout, coords, Lu, metadata=_metadata(p, report))
        return model, _finish_report(report, design, None, model, time.perf_counter() - t0, 0, history)

    backend.init()
    state = None
    meas = None
    it = 0
    res = None
    for it in range(1, ff["max_iterations"] + 1):
        model = layout_to_model(layout, coords, Lu)
        system = StructuralSystem(model)
        state0 = None if state is None else StructuralState(x_prev - coords, state.R.copy())
        t1 = time.perf_counter()
        res = solve_static(system, "dead", geometry="large-deformation", n_steps=1, state0=state0)
        state = res.state
        x_prev = coords + state.u
        meas = measure(layout, design, coords, state, res.truss_axial_force)
        g_err = float(np.abs(meas["girder_dz"]).max())
        a_err = float(np.abs(meas["anchor_dz"]).max())
        s_err = float(np.abs(meas["sag_error"]).max())
        unb_rel = max(abs(v) for v in meas["unbalance"].values()) / float(np.min(design["H"]))
        tower_dz = float(np.abs(x_prev[tower_like, 2] - X[tower_like, 2]).max())
        history.append({"iteration": it, "girder_elevation_error_max": g_err, "anchor_elevation_error_max": a_err,
                        "cable_sag_error_max": s_err, "unbalance_relative_max": unb_rel,
                        "tower_elevation_error_max": tower_dz,
                        "newton_iterations": int(sum(s.iterations for s in res.steps))})
        say(f"iteration {it}: girder {g_err * 1e3:.3f} mm, anchors {a_err * 1e3:.3f} mm, sag {s_err * 1e3:.3f} mm, "
            f"saddle unbalance {unb_rel:.2e} H, towers {tower_dz * 1e3:.2f} mm "
            f"({history[-1]['newton_iterations']} Newton iterations, {time.perf_counter() - t1:.2f} s)")
        tower_ok = (not ff["tower_precamber"]) or tower_dz <= 0.5 * ff["girder_tolerance"]
        if (max(g_err, a_err) <= ff["girder_tolerance"] and s_err <= ff["sag_tolerance"]
                and unb_rel <= ff["unbalance_tolerance"] and tower_ok):
            break
        if it == ff["max_iterations"]:
            break
        # --- corrections ---------------------------------------------------------------------------
        if ff["tower_precamber"] and not tower_ok:
            # towers first: pre-camber them by their axial shortening (a change of reference geometry,
            # outside the linearisation below); the unstressed lengths follow in the next iterations
            dz = x_prev[tower_like, 2] - X[tower_like, 2]
            coords[tower_like, 2] -= dz
            continue
        Lu = _newton_correction(layout, system, state, coords, X, Lu, meas)
    t_ff = time.perf_counter() - t0
    # --- the final model: reference geometry + the equilibrium as its initial state -----------------
    disp = state.displacements()
    report = _finish_report(report, design, meas, None, t_ff, it, history)
    report["cable_H_parabolic_error_max"] = float(np.abs(parabolic_H_check(layout, design)).max())
    model = layout_to_model(layout, coords, Lu, initial_displacement=disp, metadata=_metadata(p, report))
    # verify the saved state is an equilibrium of the saved model
    system = StructuralSystem(model)
    st = StructuralState.initial(model)
    system.dofs.place_slaves(st)
    F = system.external_force("dead")
    ev = system.evaluate(st, tangent=False)
    r = system.reduce_vector(F - ev.f_int, st)
    report["initial_state_residual"] = float(np.linalg.norm(r) / np.linalg.norm(system.reduce_vector(F, st)))
    report["run_time_s"] = time.perf_counter() - t0
    model.metadata["form_finding"]["initial_state_residual"] = report["initial_state_residual"]
    return model, report


def _finish_report(report, design, meas, model, t_ff, iterations, history):
    out = dict(report)
    out["iterations"] = iterations
    out["deck_weight"] = design["deck_weight"]
    out["bearing_reaction_share"] = design["bearing_reaction"] / design["deck_weight"]
    out["design_H"] = design["H"].tolist()
    if meas is not None:
        out["girder_elevation_error_max"] = float(np.abs(meas["girder_dz"]).max())
        out["anchor_elevation_error_max"] = float(np.abs(meas["anchor_dz"]).max())
        out["cable_sag_error_max"] = float(np.abs(meas["sag_error"]).max())
        out["tower_top_horizontal_unbalance_max"] = float(max(abs(v) for v in meas["leg_unbalance"].values()))
        out["saddle_unbalance_max"] = float(max(abs(v) for v in meas["unbalance"].values()))
        W_hangers = float(design["station_reactions"].sum())
        out["hanger_force_sum_error"] = abs(meas["hanger_vertical_sum"] - W_hangers) / design["deck_weight"]
        out["hanger_force_sum"] = meas["hanger_vertical_sum"]
        out["cable_H"] = meas["H"].tolist()
        out["cable_sag"] = meas["sag"].tolist()
        out["tower_top_displacement_max"] = float(max(np.linalg.norm(v) for v in meas["tower_top_u"].values()))
    out["form_finding_time_s"] = t_ff
    out["history"] = history
    return out


def parabolic_H_check(layout, design):
    """Per cable: H of the design state vs ``w L^2 / (8 f)`` with w the total vertical load on the main-span
    cable per horizontal length. Returns relative differences."""
    p = layout.params
    out = []
    for ci, c in enumerate(p.cables):
        path = layout.cable_paths[ci]
        sl = int(np.flatnonzero(path == layout.saddles[(0, ci)])[0])
        sr = int(np.flatnonzero(path == layout.saddles[(1, ci)])[0])
        loads = design["W"][path].copy()
        for stn in layout.stations:
            k = np.flatnonzero(path == stn["cable_nodes"][ci])
            loads[k] += design["N"][stn["hangers"][ci]]
        w = loads[sl + 1:sr].sum() / p.main_span
        f = c.sag_ratio * p.main_span
        Hp = w * p.main_span**2 / (8.0 * f)
        out.append((design["H"][ci] - Hp) / Hp)
    return np.array(out)


def _metadata(p, report):
    meta = {
        "source": f"built by taichi_flutter.bridge.builder from {p.source}",
        "bridge": {
            "builder": "suspension_bridge", "main_span": p.main_span, "side_spans": list(p.side_spans),
            "mid_span_x": 0.0, "tower_x": [-p.main_span / 2, p.main_span / 2], "girder_layout": p.girder_layout,
            "deck_width": p.deck_width, "truss_depth": p.truss_depth,
            "cable_groups": [f"cable_{i + 1}" for i in range(len(p.cables))],
            "cable_names": [c.name for c in p.cables],
        },
        "builder_parameters": _plain(p.raw),
    }
    rep = {k: v for k, v in report.items() if k not in ("history",)}
    meta["form_finding"] = _plain(rep)
    return meta


def _plain(v):
    """Plain TOML-writable copy (dict/list/float/str/bool)."""
    if isinstance(v, dict):
        return {str(k): _plain(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_plain(x) for x in v]
    if isinstance(v, np.ndarray):
        return [_plain(x) for x in v.tolist()]
    if isinstance(v, (np.floating,)):
        return float(v)
    if isinstance(v, (np.integer,)):
        return int(v)
    return v


def _newton_correction(layout, system, state, coords, X, Lu, meas):
    """One Newton step on the unstressed lengths about the current equilibrium.

    Unknowns: every hanger's ``L_u`` and, per cable, a scale factor of the main-span and of each side-span
    segment set. Targets (as many): every anchor point's elevation error, every main cable's sag error and
    every saddle's longitudinal displacement (zero: no unbalanced force on the tower top). Sensitivities
    from the tangent at the equilibrium: changing ``L_u`` of a truss by ``d`` changes its force by
    ``dN = -EA l / L_u^2 d`` at fixed geometry, i.e. a self-equilibrated load pair; ``du = K^-1`` of it.
    """

    p = layout.params
    F = system.external_force("dead")
    ev = system.evaluate(state, tangent=True, f_ext=F)
    lu = factorize(ev.K, system)
    Tm = system.dofs.transformation(state)
    x = coords + state.u
    T = layout.trusses
    n_full = 6 * len(x)

    def column(group, weights):
        v = np.zeros(n_full)
        for k, w in zip(group, weights):
            a, b = T[k]["nodes"]
            d = x[b] - x[a]
            l = np.linalg.norm(d)
            e = d / l
            dN = -T[k]["E"] * T[k]["A"] * l / Lu[k] ** 2 * w
            v[6 * a:6 * a + 3] += dN * e      # dr = -d f_int; f_int(a) = -N e, f_int(b) = +N e
            v[6 * b:6 * b + 3] -= dN * e
        return Tm.T @ v

    hangers = []
    for stn in layout.stations:
        hangers += list(stn["hangers"])
    cols, groups = [], []
    for h in hangers:
        cols.append(column([h], [1.0]))
        groups.append(("h", h))
    for ci in range(len(p.cables)):
        segs, span = layout.cable_seg[ci], layout.cable_span[ci]
        for tag in ("main", "left", "right"):
            g = segs[span == tag]
            cols.append(column(g, Lu[g]))
            groups.append((tag, g))
    B = np.column_stack(cols)
    DU = Tm @ lu.solve(B)                   # (n_full, n_unknowns)
    DU = DU.reshape(len(x), 6, -1)
    rows, err = [], []
    anchor_of = {}
    for stn in layout.stations:
        for an, h in zip(stn["anchors"], stn["hangers"]):
            anchor_of[h] = an
    for h in hangers:
        an = anchor_of[h]
        rows.append(DU[an, 2])
        err.append(x[an, 2] - X[an, 2])
    for ci, c in enumerate(p.cables):
        path = layout.cable_paths[ci]
        sl, sr = layout.saddles[(0, ci)], layout.saddles[(1, ci)]
        ks = int(np.flatnonzero(path == sl)[0]), int(np.flatnonzero(path == sr)[0])
        xs = x[path[ks[0]:ks[1] + 1], 0]
        j = int(np.searchsorted(xs, 0.0)) - 1
        j = min(max(j, 0), len(xs) - 2)
        w = (0.0 - xs[j]) / (xs[j + 1] - xs[j])
        n1, n2 = path[ks[0] + j], path[ks[0] + j + 1]
        wl = (0.0 - x[sl, 0]) / (x[sr, 0] - x[sl, 0])
        rows.append((1 - wl) * DU[sl, 2] + wl * DU[sr, 2] - (1 - w) * DU[n1, 2] - w * DU[n2, 2])
        err.append(meas["sag_error"][ci])
        for sn in (sl, sr):
            rows.append(DU[sn, 0])
            err.append(x[sn, 0] - X[sn, 0])
    S = np.array(rows)
    delta = np.linalg.solve(S, -np.array(err))
    Lu = Lu.copy()
    for (tag, g), d in zip(groups, delta):
        if tag == "h":
            Lu[g] += d
        else:
            Lu[g] *= 1.0 + d
    return Lu
