"""The optimisation core: encoded space, GP models, exact posterior, acquisition (no mjswarm)."""
