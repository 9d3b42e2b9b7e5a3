"""The geometry-mode type (taichi_flutter.fem.geometry): the user-facing words and what each mode means."""

import json

import pytest

from taichi_flutter.fem.geometry import GEOMETRIES, Geometry


def test_words_are_the_user_facing_ones_and_format_as_themselves():
    """Run specs, results files and CLI options carry the words: a Geometry compares equal to its word,
    formats and serialises (f-strings, JSON) as it."""
    assert GEOMETRIES == ("linear", "stress-stiffening", "large-deformation")
    for word in GEOMETRIES:
        g = Geometry.of(word)
        assert g == word and f"{g}" == word and str(g) == word and json.dumps(g) == f'"{word}"'
        assert Geometry.of(g) is g


def test_what_each_mode_means():
    """Constant stiffness except large deformation; the prestressed tangent except linear; modes with
    stress stiffening unless linear."""
    table = {g.value: (g.constant_stiffness, g.prestressed, g.modal) for g in Geometry}
    assert table == {"linear": (True, False, Geometry.LINEAR),
                     "stress-stiffening": (True, True, Geometry.STRESS_STIFFENING),
                     "large-deformation": (False, True, Geometry.STRESS_STIFFENING)}


def test_unknown_word_is_refused_naming_it_and_the_known_ones():
    with pytest.raises(ValueError, match=r"unknown geometry 'curved'; use one of linear, stress-stiffening, "
                                         r"large-deformation"):
        Geometry.of("curved")
