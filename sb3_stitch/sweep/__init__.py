"""Sweeps: grids of ``sb3-stitch train`` runs scheduled on Ray (``sb3-stitch sweep SPEC.yml``).

- :mod:`sb3_stitch.sweep.spec`: the YAML spec, expanded into trials and checked before anything runs;
- :mod:`sb3_stitch.sweep.trial`: one trial (start, resume or skip, from its run directory);
- :mod:`sb3_stitch.sweep.progress`: a trial's progress read from its run directory;
- :mod:`sb3_stitch.sweep.runner`: the Ray driver (the only module that imports Ray).
"""
