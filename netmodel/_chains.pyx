# cython: language_level=3, boundscheck=False, wraparound=False, cdivision=True
# cython: initializedcheck=False
"""The ``paper`` model's per-event arithmetic (see _chains.pxi), built for x86-64 baseline (or the build machine's default target)."""

include "_chains.pxi"
