"""Playing saved params back: episodes, recordings and the policy trace (``episodes``), a window at the
game's speed (``window``) and the probe of one wrong action off the greedy path (``perturbation``)."""
