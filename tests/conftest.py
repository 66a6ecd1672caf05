"""Shared test set-up: one torch thread (2-core machines) and headless MuJoCo rendering."""

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import torch as th

th.set_num_threads(1)
