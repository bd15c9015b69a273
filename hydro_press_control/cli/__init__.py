"""Command-line programs: ``hydro-press-sim``, ``hydro-press-demo``, ``hydro-press-analyze``."""
