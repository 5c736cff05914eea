"""CLI subcommands: each module here defines `register(subparsers)`.

`bench.cli` discovers every module of this package, so adding a command is
adding a file; no shared list to edit. A module's `register` adds one
subparser (it may have its own sub-subcommands) and sets `func(args) -> int`.
"""
