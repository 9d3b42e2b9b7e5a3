"""Suspension-bridge builder: parameters (``bridge.toml``, ``docs/bridge-builder.md``) -> a form-found
:class:`~taichi_flutter.model.model.Model`.

Usage::

    from taichi_flutter.bridge.builder import build_from_file
    from taichi_flutter.model import save_model
    model, report = build_from_file("models/small_suspension/bridge.toml")  # form-found: initial state =
    save_model(model, "model.toml")                                          # the dead-load equilibrium
"""

from __future__ import annotations

from pathlib import Path

from taichi_flutter.bridge.form_finding import form_find as _form_find
from taichi_flutter.bridge.layout import make_layout
from taichi_flutter.bridge.params import BridgeParams, load_bridge_params


def build_bridge(params: BridgeParams, form_find: bool = True, log=None):
    """Build the bridge; with ``form_find`` (default) run the dead-load form finding and return the model
    in its dead-load equilibrium (``initial_state``) and the form-finding report.

    Returns ``(model, report)``; ``report`` is the ``form_finding`` object of the build JSON plus counts.
    """
    layout = make_layout(params)
    return _form_find(layout, run_fe=form_find, log=log)


def build_from_file(path: str | Path, form_find: bool = True, log=None):
    """``build_bridge(load_bridge_params(path))``."""
    return build_bridge(load_bridge_params(path), form_find=form_find, log=log)
