"""Model core: constants with sources, the CasADi vehicle model, effectiveness, linearization, LTI tools,
code generation, options, validation and errors.  Imports nothing from any other layer."""
