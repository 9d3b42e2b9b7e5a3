"""Helpers shared by CLI subcommands: JSON output (:mod:`taichi_flutter.io.json_output`), numeric ranges."""

from __future__ import annotations

import numpy as np

from taichi_flutter.io.json_output import write_json  # noqa: F401 (the commands' JSON output, re-exported)
from taichi_flutter.runs.ranges import parse_range  # noqa: F401 (re-exported: the run layer parses ranges too)
