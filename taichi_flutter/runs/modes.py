"""Modes of a batch's model about its initial state, computed lazily and grown until a mode label is found:
the mode names of perturbations and damping modes resolve here."""

from __future__ import annotations

import re

from taichi_flutter.errors import UserError
from taichi_flutter.fem.geometry import Geometry

MAX_MODES = 160
"""Most modes computed to find a mode label (the search doubles from the spec's ``modes``)."""


class ModeBook:
    """Modes of the solver's geometry about the initial state, computed lazily and grown until a label is
    found (labels: :func:`taichi_flutter.analysis.mode_labels.label_modes`)."""

    def __init__(self, system, state, geometry, f_ext, n_first):
        self.system, self.state, self.f_ext = system, state, f_ext
        self.geometry = Geometry.of(geometry).modal
        self.n_first = max(1, int(n_first))
        self.n_max = max(1, min(MAX_MODES, system.dofs.n_free - 2))
        self.res, self.labels = None, []

    @classmethod
    def fixed(cls, system, state, modes) -> "ModeBook":
        """A book of modes computed elsewhere (a :class:`~taichi_flutter.fem.modal.ModalResult`; the study: the
        frequency-domain problem's, so both domains perturb along the same shapes): never recomputed."""
        book = cls(system, state, Geometry.STRESS_STIFFENING, None, len(modes.omega))
        book.res, book.n_max = modes, len(modes.omega)
        try:
            from taichi_flutter.analysis.mode_labels import label_modes

            book.labels = list(label_modes(system.model, modes))
        except Exception:  # noqa: BLE001 - labels are a convenience
            book.labels = [None] * book.n_max
        return book

    def _compute(self, n):
        from taichi_flutter.analysis.mode_labels import label_modes
        from taichi_flutter.fem.modal import modal_analysis

        n = min(int(n), self.n_max)
        try:
            self.res = modal_analysis(self.system, n, state=self.state, geometry=self.geometry, f_ext=self.f_ext)
        except Exception as exc:  # noqa: BLE001 - a singular tangent etc.: a user-facing message
            raise UserError(f"modal analysis of {n} modes failed ({exc})") from None
        try:
            self.labels = list(label_modes(self.system.model, self.res))
        except Exception:  # noqa: BLE001 - labels are a convenience
            self.labels = [None] * n

    def resolve(self, spec: str, option: str) -> int:
        """0-based index of a mode given as a label (V-S-1) or a 1-based number."""
        spec = str(spec).strip()
        if re.fullmatch(r"\d+", spec):
            j = int(spec) - 1
            if not 0 <= j < self.n_max:
                raise UserError(f"{option}: mode number {spec} outside 1..{self.n_max}")
            if self.res is None or len(self.labels) <= j:
                self._compute(max(self.n_first, j + 1))
            return j
        n = self.n_first if self.res is None else len(self.labels)
        while True:
            if self.res is None or len(self.labels) < n:
                self._compute(n)
            if spec in self.labels:
                return self.labels.index(spec)
            if len(self.labels) >= self.n_max:
                break
            n = min(2 * len(self.labels), self.n_max)
        known = ", ".join(f"{i + 1}:{lab}" for i, lab in enumerate(self.labels) if lab) or "none"
        raise UserError(f"{option}: unknown mode {spec!r}: no mode has this label among the {len(self.labels)} lowest "
                   f"modes; give a label or a 1-based mode number (labels: {known})")

    def describe(self, j) -> str:
        lab = self.labels[j] if j < len(self.labels) else None
        return f"{lab} (mode {j + 1})" if lab else f"mode {j + 1}"
