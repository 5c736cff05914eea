"""Running an experiment: the engine, plans and their steps, preflight, the runner."""
