"""Command-line entry points (``lce-car``)."""
