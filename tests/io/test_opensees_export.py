"""OpenSeesPy peer model (taichi_flutter.io.opensees) against closed forms; independent of our solvers.

Oracles: Euler-Bernoulli cantilever (beta_1 L = 1.8751040687), uniform-shaft torsion, taut string and
Mattiasson's elastica (all from docs/references.md or textbooks, as stated per test).
"""

import time

import numpy as np
import pytest

pytest.importorskip("openseespy.opensees", reason="openseespy is not importable (pip install openseespy; "
                                                   "needs Debian libblas3 liblapack3)")

from taichi_flutter.conventions import GRAVITY  # noqa: E402
from taichi_flutter.io import opensees as tos  # noqa: E402
from taichi_flutter.model.toml_io import model_from_dict  # noqa: E402

E, G, RHO = 2.1e11, 8.1e10, 7850.0
A, IY, IZ, J = 0.01, 2e-5, 8e-6, 2e-7  # Iy != Iz so the two bending planes are told apart
BETA1 = 1.8751040687


def _base(name):
    return {"format": "taichi-flutter-model", "version": 1, "name": name}


def _cantilever(n_el=10, L=10.0, orientation=(0.0, 0.0, 1.0), rotary=None, section=None, nodal=None, gravity=0.0):
    d = _base("cantilever")
    d["nodes"] = [{"id": i + 1, "x": L * i / n_el, "y": 0.0, "z": 0.0} for i in range(n_el + 1)]
    d["materials"] = {"steel": {"E": E, "G": G, "density": RHO}}
    sec = {"A": A, "Iy": IY, "Iz": IZ, "J": J, "material": "steel"}
    if rotary is not None:
        sec["rotary_inertia_per_length"] = rotary
    sec.update(section or {})
    d["sections"] = {"s": sec}
    d["beams"] = [{"id": i + 1, "nodes": [i + 1, i + 2], "section": "s", "orientation": list(orientation)}
                  for i in range(n_el)]
    d["supports"] = [{"node": 1, "fixed": "all"}]
    lc = {"gravity": gravity}
    if nodal:
        lc["nodal"] = nodal
    d["load_cases"] = {"lc": lc}
    return model_from_dict(d)


def _cable(n_el=20, L=100.0, H=1.0e6, EA=2.0e9, m=100.0, tension_only=False):
    d = _base("cable")
    d["nodes"] = [{"id": i + 1, "x": L * i / n_el, "y": 0.0, "z": 0.0} for i in range(n_el + 1)]
    h = L / n_el
    d["trusses"] = [{"id": i + 1, "nodes": [i + 1, i + 2], "A": 0.01, "E": EA / 0.01, "mass_per_length": m,
                     "unstressed_length": h / (1.0 + H / EA), "tension_only": tension_only} for i in range(n_el)]
    d["supports"] = [{"node": 1, "fixed": "all"}, {"node": n_el + 1, "fixed": "all"}]
    return model_from_dict(d)


def _dominant_dof(mode):
    return int(np.argmax((mode**2).sum(axis=0)))


# --- (1) cantilever: bending in both planes and torsion ---------------------------------------------
@pytest.mark.parametrize("orientation", [(0.0, 0.0, 1.0), (0.0, 1.0, 0.0)])
@pytest.mark.parametrize("rotary", [None, 1e-9, 5e-7])
def test_cantilever_frequencies_closed_form(orientation, rotary):
    """10 beams; first bending frequency in y and z and first torsion frequency vs closed form.

    Tolerance 1 %: lumped mass (half an element's mass at each node) converges as h^2 and is -0.46 % low
    on 10 elements for bending, -0.10 % for torsion (measured; -0.12 %, -0.03 % on 20). Rotary inertia:
    default m I/A (physical, slender beam: effect ~1e-5), near zero, and ~10x physical: none may move the
    first modes beyond that, and the inertia handed to OpenSees must be exactly the lumped one.
    """
    L, n_el = 10.0, 10
    model = _cantilever(n_el, L, orientation, rotary)
    f, modes = tos.eigen_frequencies(model, 12, return_modes=True)
    m = RHO * A
    # vecxz = +z: local z = global z, so z-deflection bends about local y (EIy); vecxz = +y swaps them.
    I_z_plane, I_y_plane = (IY, IZ) if orientation[2] else (IZ, IY)
    expected = {
        1: BETA1**2 / (2 * np.pi * L**2) * np.sqrt(E * I_y_plane / m),  # UY bending
        2: BETA1**2 / (2 * np.pi * L**2) * np.sqrt(E * I_z_plane / m),  # UZ bending
        3: 1.0 / (4.0 * L) * np.sqrt(G * J / (RHO * (IY + IZ))),  # RX torsion, (2n-1) pi/(2L) sqrt(GJ/Ip)
    }
    dom = [_dominant_dof(modes[k]) for k in range(len(f))]
    for dof, ref in expected.items():
        got = f[dom.index(dof)]
        assert abs(got / ref - 1) < 0.01, (dof, got, ref)
    # the rotary inertia that went to OpenSees is the lumped rule (tip node: half an element)
    r = m * IY / A if rotary is None else rotary
    r_other = m * IZ / A if rotary is None else rotary
    tip = tos.build(model).masses[-1]
    h = L / n_el
    np.testing.assert_allclose(tip[:3], m * h / 2, rtol=1e-12)
    np.testing.assert_allclose(tip[3], RHO * (IY + IZ) * h / 2, rtol=1e-12)
    # (about global y, about global z): vecxz = +z keeps local y = global y; vecxz = +y makes local y = -z
    want = (r, r_other) if orientation[2] else (r_other, r)
    np.testing.assert_allclose(tip[4:], np.array(want) * h / 2, rtol=1e-12)


def test_nodal_masses_override_matches_element_lumping():
    """Handing over our lumped masses (elements massless) gives the same modes as -rho + ops.mass."""
    model = _cable(n_el=10)
    masses = tos.lumped_masses(model)
    f1 = tos.eigen_frequencies(model, 6)
    f2 = tos.eigen_frequencies(model, 6, nodal_masses=masses)
    np.testing.assert_allclose(f1, f2, rtol=1e-10)
    np.testing.assert_allclose(tos.build(model).masses[:, :3], masses[:, :3], rtol=1e-14)


# --- (2) taut prestressed cable ------------------------------------------------------------------------
def test_taut_cable_first_frequency():
    """corotTruss cable, prestress H via unstressed length: f1 = (1/2L) sqrt(H/m) (docs/references.md: taut string).

    Within 1 % (lumped string on 20 elements: -0.10 %); both transverse planes; the tension in every
    element equals EA (L - L_u)/L_u exactly (the InitStrainMaterial mapping).
    """
    L, H, m, EA = 100.0, 1.0e6, 100.0, 2.0e9
    model = _cable(20, L, H, EA, m)
    f, modes = tos.eigen_frequencies(model, 4, return_modes=True)
    ref = 1.0 / (2 * L) * np.sqrt(H / m)
    assert abs(f[0] / ref - 1) < 0.01 and abs(f[1] / ref - 1) < 0.01, (f, ref)
    assert {_dominant_dof(modes[0]), _dominant_dof(modes[1])} == {1, 2}
    om = tos.build(model)
    assert len(om.auto_fixed) == model.n_nodes  # truss-only nodes: rotations fixed
    import openseespy.opensees as ops

    forces = [ops.basicForce(int(t))[0] for t in om.truss_tags]
    np.testing.assert_allclose(forces, H, rtol=1e-12)


@pytest.mark.parametrize("linear", [False, True])
def test_truss_prestress_law_is_exact(linear):
    """One truss, free end along x: our law N = EA (l - L_u)/L_u gives l = L_u (1 + P/EA); OpenSees with
    E' = E L/L_u, eps0 = 1 - L_u/L must reproduce it (reference tension and stiffness both)."""
    L, Lu, EA = 10.0, 9.99, 1.0e8
    for P in (0.0, 3.0e5):
        d = _base("bar")
        d["nodes"] = [{"id": 1, "x": 0.0, "y": 0.0, "z": 0.0}, {"id": 2, "x": L, "y": 0.0, "z": 0.0}]
        d["trusses"] = [{"id": 1, "nodes": [1, 2], "A": 1.0, "E": EA, "unstressed_length": Lu, "mass_per_length": 1.0}]
        d["supports"] = [{"node": 1, "fixed": "all"}, {"node": 2, "fixed": ["uy", "uz"]}]
        d["load_cases"] = {"pull": {"nodal": [{"node": 2, "force": [P, 0.0, 0.0]}]}}
        u = tos.static_solve(model_from_dict(d), "pull", n_steps=2, linear=linear)
        assert u[1, 0] == pytest.approx(Lu * (1 + P / EA) - L, rel=1e-9, abs=1e-12)


def test_tension_only_truss_carries_no_compression():
    """Two parallel bars, one tension-only: pushing is resisted by one bar, pulling by both."""
    L, EA, P = 5.0, 1.0e8, 1.0e4
    for sign, n_active in ((+1.0, 2), (-1.0, 1)):
        d = _base("pair")
        d["nodes"] = [{"id": 1, "x": 0.0, "y": 0.0, "z": 0.0}, {"id": 2, "x": 0.0, "y": 1.0, "z": 0.0},
                      {"id": 3, "x": L, "y": 0.5, "z": 0.0}]
        d["trusses"] = [{"id": 1, "nodes": [1, 3], "A": 1.0, "E": EA, "mass_per_length": 1.0},
                        {"id": 2, "nodes": [2, 3], "A": 1.0, "E": EA, "mass_per_length": 1.0, "tension_only": True}]
        d["supports"] = [{"node": 1, "fixed": "all"}, {"node": 2, "fixed": "all"},
                         {"node": 3, "fixed": ["uy", "uz"], "springs": {"uy": 1.0}}]
        d["load_cases"] = {"p": {"nodal": [{"node": 3, "force": [sign * P, 0.0, 0.0]}]}}
        u = tos.static_solve(model_from_dict(d), "p", n_steps=1, linear=True)
        Lb = np.hypot(L, 0.5)
        k_bar = EA / Lb * (L / Lb) ** 2
        assert u[2, 0] == pytest.approx(sign * P / (n_active * k_bar), rel=1e-6)


# --- (3) large deflection: Mattiasson ------------------------------------------------------------------
def test_mattiasson_cantilever_tip_load():
    """20 Corotational beams, dead tip load alpha = P L^2/EI = 2: w/L = 0.49346, u/L = 0.16064
    (Mattiasson 1981, docs/references.md); within 1 % (inextensible: EA L^2/EI = 1e6)."""
    L, EI = 1.0, 1.0e3
    P = 2.0 * EI / L**2
    model = _cantilever(20, L, section={"A": 100.0, "Iy": EI / E, "Iz": EI / E, "J": EI / G},
                        nodal=[{"node": 21, "force": [0.0, 0.0, -P]}])
    u = tos.static_solve(model, "lc", n_steps=10)
    w, s = -u[-1, 2] / L, -u[-1, 0] / L
    assert w == pytest.approx(0.49346, rel=0.01)
    assert s == pytest.approx(0.16064, rel=0.01)
    assert u[-1, 4] == pytest.approx(0.78175, rel=0.01)  # tip rotation (about +y for -z deflection)


def test_gravity_and_springs_linear():
    """Self weight as lumped masses times g (linear beams): tip w -> q L^4/(8 EI) (lumped nodal loads,
    20 elements: < 0.5 %); a grounded spring at the tip: w = P / (3EI/L^3 + k)."""
    L = 10.0
    model = _cantilever(20, L, gravity=1.0)
    u = tos.static_solve(model, "lc", n_steps=1, linear=True)
    q = RHO * A * GRAVITY
    assert -u[-1, 2] == pytest.approx(q * L**4 / (8 * E * IY), rel=0.005)

    d = _base("spring")
    d["nodes"] = [{"id": 1, "x": 0.0, "y": 0.0, "z": 0.0}, {"id": 2, "x": L, "y": 0.0, "z": 0.0}]
    d["materials"] = {"steel": {"E": E, "G": G, "density": RHO}}
    d["sections"] = {"s": {"A": A, "Iy": IY, "Iz": IZ, "J": J, "material": "steel"}}
    d["beams"] = [{"id": 1, "nodes": [1, 2], "section": "s", "orientation": [0.0, 0.0, 1.0]}]
    k, P = 5.0e3, 1.0e3
    d["supports"] = [{"node": 1, "fixed": "all"}, {"node": 2, "springs": {"uz": k}}]
    d["load_cases"] = {"p": {"nodal": [{"node": 2, "force": [0.0, 0.0, -P]}]}}
    u = tos.static_solve(model_from_dict(d), "p", n_steps=1, linear=True)
    assert -u[1, 2] == pytest.approx(P / (3 * E * IY / L**3 + k), rel=1e-9)


# --- (4) rigid links -----------------------------------------------------------------------------------
def _frame_with_offset_mass(rigid: bool):
    """Cantilever of 5 beams with a 200 kg mass 1.5 m off the tip (along y), attached by a rigid link or
    by a massless, 1e4 times stiffer beam."""
    n_el, L = 5, 10.0
    d = _base("offset")
    d["nodes"] = [{"id": i + 1, "x": L * i / n_el, "y": 0.0, "z": 0.0} for i in range(n_el + 1)]
    d["nodes"].append({"id": 100, "x": L, "y": 1.5, "z": 0.0})
    d["materials"] = {"steel": {"E": E, "G": G, "density": RHO}, "stiff": {"E": 1e4 * E, "G": 1e4 * G}}
    d["sections"] = {"s": {"A": A, "Iy": IY, "Iz": IZ, "J": 100 * J, "material": "steel"},
                     "r": {"A": A, "Iy": IY, "Iz": IZ, "J": J, "material": "stiff", "mass_per_length": 0.0}}
    d["beams"] = [{"id": i + 1, "nodes": [i + 1, i + 2], "section": "s", "orientation": [0.0, 0.0, 1.0]}
                  for i in range(n_el)]
    if rigid:
        d["rigid_links"] = [{"id": 1, "master": n_el + 1, "slaves": [100]}]
    else:
        d["beams"].append({"id": 99, "nodes": [n_el + 1, 100], "section": "r", "orientation": [0.0, 0.0, 1.0]})
    d["supports"] = [{"node": 1, "fixed": "all"}]
    d["nodal_masses"] = [{"node": 100, "mass": 200.0, "inertia": [1.0, 1.0, 1.0]}]
    return model_from_dict(d)


def test_rigid_link_builds_and_eigen_runs():
    """rigidLink('beam') + Transformation: both eigen solvers run and agree, and match the same mass
    hung on a very stiff massless beam (0.1 %)."""
    rigid = _frame_with_offset_mass(True)
    f_lapack = tos.eigen_frequencies(rigid, 6, solver="fullGenLapack")
    f_arpack = tos.eigen_frequencies(rigid, 6, solver="genBandArpack")
    np.testing.assert_allclose(f_lapack, f_arpack, rtol=1e-8)
    f_beam = tos.eigen_frequencies(_frame_with_offset_mass(False), 6, solver="fullGenLapack")
    np.testing.assert_allclose(f_lapack, f_beam, rtol=1e-3)
    assert np.all(f_lapack > 0) and np.all(np.diff(f_lapack) >= 0)
    # static: the slave follows its master rigidly (small rotation)
    u = tos.static_solve(rigid, _tip_torque_case(rigid), n_steps=1, linear=True)
    tip, slave = u[5], u[6]
    np.testing.assert_allclose(slave[:3], tip[:3] + np.cross(tip[3:], [0.0, 1.5, 0.0]), atol=1e-12)


def _tip_torque_case(model):
    from taichi_flutter.model.model import LoadCase

    nodal = np.zeros((model.n_nodes, 6))
    nodal[5, 3] = 1.0e3
    nodal[6, 2] = -2.0e3
    return LoadCase("t", 0.0, nodal)


# --- explicit transient --------------------------------------------------------------------------------
@pytest.mark.parametrize("integrator", ["CentralDifference", "ExplicitDifference"])
def test_explicit_transient_sdof_matches_discrete_central_difference(integrator):
    """A mass on a bar (one free DOF), initial velocity v0: central difference has the exact discrete
    solution u_n = (dt v0 / sin(w_d dt)) sin(w_d t_n), sin(w_d dt/2) = w dt/2; both integrators match it."""
    Lb, EA, m, v0 = 1.0, 100.0, 1.0, 1.0
    d = _base("sdof")
    d["nodes"] = [{"id": 1, "x": 0.0, "y": 0.0, "z": 0.0}, {"id": 2, "x": Lb, "y": 0.0, "z": 0.0}]
    d["trusses"] = [{"id": 1, "nodes": [1, 2], "A": 1.0, "E": EA, "mass_per_length": 0.0}]
    d["supports"] = [{"node": 1, "fixed": "all"}, {"node": 2, "fixed": ["uy", "uz"]}]
    d["nodal_masses"] = [{"node": 2, "mass": m}]
    model = model_from_dict(d)
    dt, n = 0.05, 60
    v = np.zeros((2, 6))
    v[1, 0] = v0
    t, u = tos.explicit_transient(model, dt, n, record_nodes=[1], initial_velocity=v, integrator=integrator)
    w = np.sqrt(EA / Lb / m)
    wd = 2.0 / dt * np.arcsin(w * dt / 2.0)
    np.testing.assert_allclose(u[:, 0, 0], dt * v0 / np.sin(wd * dt) * np.sin(wd * t), atol=1e-12)


def test_explicit_transient_cantilever_free_vibration():
    """Small frame, initial velocity along its first z-bending mode: ExplicitDifference and
    CentralDifference (impulse start) agree, and the tip's first zero crossing comes at half the eigen
    period (within 1 %; sampling dt/T ~ 0.1 %)."""
    model = _cantilever(4, 2.0, section={"Iz": 1e-4})
    f, modes = tos.eigen_frequencies(model, 6, return_modes=True)
    k = [_dominant_dof(mo) for mo in modes].index(2)
    dt = 2e-5
    n = int(round(0.6 / f[k] / dt))
    v = 0.01 * modes[k] * np.sign(modes[k][4, 2])
    t, ua = tos.explicit_transient(model, dt, n, record_nodes=[4], initial_velocity=v, integrator="ExplicitDifference")
    _, ub = tos.explicit_transient(model, dt, n, record_nodes=[4], initial_velocity=v)
    np.testing.assert_allclose(ua, ub, atol=1e-9 * np.abs(ua).max())
    z = ua[:, 0, 2]
    crossings = t[1:][(z[:-1] > 0) & (z[1:] <= 0)]
    assert crossings[0] == pytest.approx(0.5 / f[k], rel=0.01)


def test_build_is_deterministic_and_quiet(capfd):
    model = _frame_with_offset_mass(True)
    f1 = tos.eigen_frequencies(model, 4)
    f2 = tos.eigen_frequencies(model, 4)
    assert np.array_equal(f1, f2)
    out, err = capfd.readouterr()
    assert out == "" and err == ""  # OpenSees' messages go to its log file (quiet=True), not to the terminal
    f3, _ = tos.timed(tos.eigen_frequencies, model, 4, repeat=2)
    assert np.array_equal(f3, f1)  # the result of the last run
    t0 = time.perf_counter()
    _, best = tos.timed(time.sleep, 0.02, repeat=3)
    assert 0.02 <= best <= (time.perf_counter() - t0) / 3  # the best of 3 runs, each >= 0.02 s
