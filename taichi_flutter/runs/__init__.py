"""The run layer: what a batch of cases is (:mod:`.cases`, :mod:`.spec`), how it is resolved against a model
(:mod:`.batch`), integrated (:mod:`.explicit_driver`, :mod:`.implicit_driver`, :mod:`.executor`) and written
(:mod:`.results_builder`). ``docs/run-layer.md``."""
