"""Subcommands of the ``reorient`` CLI, one module each (see :mod:`reorient.cli`)."""
