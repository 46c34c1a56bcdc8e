"""The factored model: ``problem`` (FactoredProblem), ``belief`` (eq. 1 per cell),
``information`` (eq. 2 per cell).  The same names as mabsense.reference's model,
belief and information modules."""
