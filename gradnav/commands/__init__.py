"""Subcommands of the ``gradnav`` command line, one module each."""
