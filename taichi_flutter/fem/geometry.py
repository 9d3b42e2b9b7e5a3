"""The geometry mode of a structural analysis: one type that knows what each mode means.

``large-deformation``  full corotational internal force and consistent tangent at the current state
                       (ANSYS "NLGEOM,ON").
``stress-stiffening``  the tangent (material + geometric) at the initial state, held constant:
                       ``f_int = f_int(initial) + K_t(initial) dq`` (ANSYS "STIFF,ON").
``linear``             the material stiffness at the model's reference geometry, no prestress, no
                       geometric stiffness.

The words are the user-facing ones (run specs, results files, CLI options): :class:`Geometry` is a ``str``
enumeration, so ``Geometry.LINEAR == "linear"`` and it formats as its word. Which stiffness a mode starts
from is :meth:`taichi_flutter.fem.system.StructuralSystem.initial_tangent`.
"""

from __future__ import annotations

from enum import Enum


class Geometry(str, Enum):
    """A geometry mode (its value is the user-facing word)."""

    LINEAR = "linear"
    STRESS_STIFFENING = "stress-stiffening"
    LARGE_DEFORMATION = "large-deformation"

    def __str__(self) -> str:
        return self.value

    def __format__(self, spec: str) -> str:
        return format(self.value, spec)

    @classmethod
    def of(cls, value) -> Geometry:
        """The mode named ``value`` (a word of :data:`GEOMETRIES` or a Geometry); ValueError if unknown."""
        try:
            return cls(value)
        except ValueError:
            raise ValueError(f"unknown geometry {value!r}; use one of {', '.join(GEOMETRIES)}") from None

    @property
    def constant_stiffness(self) -> bool:
        """True where the solver holds its initial stiffness constant (every mode but large deformation)."""
        return self is not Geometry.LARGE_DEFORMATION

    @property
    def prestressed(self) -> bool:
        """True where the stiffness is the tangent at the state (material + geometric), False for the
        material stiffness alone (``linear``)."""
        return self is not Geometry.LINEAR

    @property
    def modal(self) -> Geometry:
        """The geometry of the modes about the initial state: stress stiffening unless linear (a
        large-deformation solver's modes are those of its tangent there)."""
        return Geometry.STRESS_STIFFENING if self.prestressed else Geometry.LINEAR


#: the words of the geometry modes, in the order the CLI and error messages list them
GEOMETRIES = tuple(g.value for g in Geometry)
