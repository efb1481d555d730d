"""Subcommands of the ``testbed`` command line, one module each."""
