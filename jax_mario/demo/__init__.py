"""The demonstration: a beam search over save states from the level start to the flag (``search``) and
its corrections of one wrong action off the path (``repairs``)."""

from jax_mario.demo.cache import Demo, DemoError, cached_demo, find_demo

__all__ = ["Demo", "DemoError", "cached_demo", "find_demo"]
