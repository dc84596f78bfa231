"""The campaign engine: loop, store, executors, objective, settings, progress, confirmation."""
