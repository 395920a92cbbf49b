"""The game: the paper's Mario environment (``mario``), its action sets, the per-frame preprocessing,
the pixel corridor CI learns on, sticky actions, and several environments stepped in parallel (``actors``)."""
