"""Small structural models built with ModelBuilder, shared by several test files."""

from taichi_flutter.model.model_builder import ModelBuilder


def unit_cantilever(n=20, *, length=1.0, EI=1.0, E=1.0e4, area_ratio=1.0e5, tip_force=0.0, tip_moment=0.0,
                    mass_per_length=None, name="cantilever"):
    """Cantilever along +x clamped at x = 0, ``n`` beams, bending stiffness ``EI`` in both planes
    (``I = EI / E``, ``J = 2 I``, ``G = E / 2.6``), ``A = area_ratio I``: with the default 1e5 the axial
    strain under the loads of the tests is ~1e-4, practically inextensible as the closed forms assume.

    Load case "tip": ``tip_force`` along z and ``tip_moment`` about -y (both bend toward +z).
    Mass: density 1 (``A`` per length) unless ``mass_per_length`` is given (then density 0, that mass per
    length and a polar mass of 1e-3 of it)."""
    b = ModelBuilder(name)
    inertia = EI / E
    density = 1.0 if mass_per_length is None else 0.0
    b.material("m", E=E, G=E / 2.6, density=density)
    mass = {} if mass_per_length is None else {"mass_per_length": mass_per_length,
                                               "polar_mass_per_length": 1e-3 * mass_per_length}
    b.section("s", A=area_ratio * inertia, Iy=inertia, Iz=inertia, J=2 * inertia, material="m", **mass)
    ids = [b.node(length * i / n, 0.0, 0.0) for i in range(n + 1)]
    for i in range(n):
        b.beam(ids[i], ids[i + 1], "s")
    b.fix(ids[0])
    load = {"node": ids[-1], "force": [0.0, 0.0, tip_force]}
    if tip_moment:
        load["moment"] = [0.0, -tip_moment, 0.0]
    b.load_case("tip", nodal=[load])
    return b.build()
