"""continuum-bench: hardware-in-the-loop test bench for continuum robots."""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("continuum-bench")
except PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0.0.0+unknown"
