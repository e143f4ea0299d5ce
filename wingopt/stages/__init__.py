"""Stage functions: pure ``run(inputs, params, ctx) -> outputs`` (see wingopt.pipeline)."""
