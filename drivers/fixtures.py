"""The fixtures a bench can mount: a test object each (the simulated bench has a plant per fixture)."""

#: fixture names, as plans (`bench.running.plan.Mount`), configs ([sim] fixture) and the CLI spell them
FIXTURES = ("gccr", "notched", "friction", "cylinder", "spring")
