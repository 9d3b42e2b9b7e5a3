"""Small deck models for the full-mode / multimode tests (built with ModelBuilder)."""

from __future__ import annotations

import numpy as np

from taichi_flutter.model.model_builder import ModelBuilder

from taichi_flutter.aero.synthetic import TRUSS_SECTION

# a generic steel-truss deck (f_a / f_h = 1.548, the paper's T-S-1 / V-S-1 ratio) for the closed-form tests
B, M_DECK, I_DECK, FH, FA = 32.0, 37000.0, 5.0e6, 0.105, 0.1625
# paper_1650m's equivalent section, which the synthetic truss FD set models/aero/truss_girder_synthetic.csv
# is made for (soft flutter at 28 m/s, LCOs 3-8 deg at 32-44 m/s): the decks for the tests that use that set
TRUSS_DECK = dict(fh=TRUSS_SECTION["fh"], fa=TRUSS_SECTION["fa"], m=TRUSS_SECTION["m"], Ip=TRUSS_SECTION["I"])
E, G = 2.0e11, 8.0e10


def uniform_deck(n_el=40, L=1000.0, fh=FH, fa=FA, m=M_DECK, Ip=I_DECK, ends="pinned", lateral_factor=30.0,
                 torsion_ends="fixed", rotary_inertia=1.0e3):
    """A straight uniform deck beam along x (deck group = all nodes, span order).

    ``ends``: "pinned" (simply supported for bending: sine modes, f_n = n^2 f_1) or "clamped".
    Torsion restrained at both ends (sine modes, f_n = n f_1). EI and GJ are chosen so that the
    continuous beam's first vertical / torsional frequencies are ``fh`` / ``fa``; lateral bending is
    ``lateral_factor`` times stiffer than vertical; ``rotary_inertia`` (kg m^2/m) about the bending axes."""
    beta = np.pi if ends == "pinned" else 4.730040745
    EIv = (2 * np.pi * fh) ** 2 * m * (L / beta) ** 4
    GJ = (2 * np.pi * fa) ** 2 * Ip * (L / np.pi) ** 2
    b = ModelBuilder("uniform-deck")
    b.material("steel", E=E, G=G, density=0.0)
    A = 1.0
    b.section("deck", A=A, Iy=EIv / E, Iz=lateral_factor * EIv / E, J=GJ / G, material="steel",
              mass_per_length=m, polar_mass_per_length=Ip, rotary_inertia_per_length=rotary_inertia)
    ids = [b.node(L * i / n_el, 0.0, 0.0) for i in range(n_el + 1)]
    for i in range(n_el):
        b.beam(ids[i], ids[i + 1], "deck", orientation=(0.0, 0.0, 1.0))
    if ends == "pinned":
        b.fix(ids[0], ["ux", "uy", "uz", "rx"])
        b.fix(ids[-1], ["uy", "uz", "rx"])
    else:
        b.fix(ids[0], "all")
        b.fix(ids[-1], ["uy", "uz", "rx", "ry", "rz"])
    b.group("deck", ids)
    return b.build()
