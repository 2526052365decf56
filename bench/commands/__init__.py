"""One module per ``f2f`` subcommand: its argument parsing and its ``main``, nothing else.

Each module exposes ``add_arguments(parser)`` and ``main(args) -> int`` and calls library
code in ``sim``, ``faults``, ``datagen``, ``learn`` and ``bench``, none of which parses
arguments. :mod:`bench.cli` imports only the module of the command being run.
"""
