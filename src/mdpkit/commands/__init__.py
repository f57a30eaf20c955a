"""One module per ``mdpkit`` subcommand, each exposing ``register(subparsers)``.

A subcommand parses its arguments, calls the library and presents the result; it holds no
algorithm of its own. Shared presentation helpers are in :mod:`mdpkit.commands._common`.
"""
