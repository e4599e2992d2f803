"""validation: the report a user reads to decide whether to trust netmodel.

``python -m validation report --out DIR INPUTS...`` builds a self-contained HTML page
(off-screen pyvista renders, tables, extracts of the data it read) from netmodel and
dem_check result files; ``python -m validation all --out DIR [--quick]`` first runs the jobs
it needs. Modules: :mod:`~validation.cli` (command line), :mod:`~validation.jobs` (the
``all`` jobs), :mod:`~validation.stability` (the numerical stability study),
:mod:`~validation.inputs` (reading and classifying inputs, data extracts),
:mod:`~validation.metrics` (figures of merit read off stored fields),
:mod:`~validation.figures` and :mod:`~validation.render` (the PNGs),
:mod:`~validation.report` (the page).
"""
