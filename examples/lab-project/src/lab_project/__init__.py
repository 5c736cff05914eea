"""A lab's own experiments for continuum-bench (registered by entry point: see pyproject.toml)."""
