"""The command lines: ``terrain-skeleton``, ``terrain-dem`` and ``terrain-generalize`` (SPEC §13)."""
