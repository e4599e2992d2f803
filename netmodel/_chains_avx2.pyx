# cython: language_level=3, boundscheck=False, wraparound=False, cdivision=True
# cython: initializedcheck=False
"""The ``paper`` model's per-event arithmetic (see _chains.pxi), built for AVX2 (its element-wise loops vectorised four doubles wide; without FMA)."""

include "_chains.pxi"
