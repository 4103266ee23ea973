"""Shared pytest setup: one torch thread (5x faster SB3 on 2 cores), headless pygame."""

import os

os.environ.pop("SDL_VIDEODRIVER", None)  # 'dummy' renders black frames in highway-env; offscreen is picked by itself

import torch
from hypothesis import settings

torch.set_num_threads(1)

settings.register_profile("default", deadline=None, max_examples=40)
settings.load_profile("default")
