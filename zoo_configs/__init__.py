"""The shipped rl-zoo style configs, as package data.

The folder stays at the repository's top level, where users look for it (``--conf zoo_configs/...``),
and is also installed with the package, so that a wheel install finds every config:
:data:`sb3_stitch.config.CONFIG_DIR` locates it through :mod:`importlib.resources`, in a checkout and
in site-packages alike. This file holds no code; it only makes the folder a package.
"""
