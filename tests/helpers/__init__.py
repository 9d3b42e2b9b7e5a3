"""Shared test helpers: paths of the shipped files (:mod:`.paths`), small model builders (:mod:`.models`,
:mod:`.decks`). Imported as ``tests.helpers`` (the repository root is on ``sys.path`` through the
``pythonpath`` setting of pytest in pyproject.toml)."""
