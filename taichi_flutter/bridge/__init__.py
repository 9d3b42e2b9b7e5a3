"""The suspension-bridge builder, above the structural core (it runs the FE statics for form finding):
:mod:`.params` (``bridge.toml``), :mod:`.layout` (topology, design geometry, the Model of a layout),
:mod:`.form_finding` (dead-load form finding), :mod:`.builder` (parameters -> form-found model).
``docs/bridge-builder.md``."""
