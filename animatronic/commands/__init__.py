"""Subcommands of the ``animatronic`` CLI, one module each (see :mod:`animatronic.cli`)."""
