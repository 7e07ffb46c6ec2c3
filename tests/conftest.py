"""Shared test set-up.

Tests run in parallel processes (``pytest -n 2`` on 2 cores); torch's default of one intra-op thread
per core would oversubscribe the machine, and its spinning OpenMP workers then slow small updates by
an order of magnitude, so every test process uses one torch thread.
"""

import torch

torch.set_num_threads(1)
