"""The studies: the runs that produce the project's figures and numbers, on the library's public API.

* :mod:`.paper` — the seed paper's hip-swing experiment (Figs. 5–9, ``nms-gym reproduce``), figures in
  :mod:`.paper_figures`;
* :mod:`.walking` — the walker under a constant command: runs, gait metrics, the aid search, pushes, command sweeps
  and figures (``nms-gym walk``);
* :mod:`.bg_validation` — the basal-ganglia circuit's validation (``nms-gym bg``).

The library (everything else in ``nms_gym``) never imports a study (``tests/test_architecture.py``); the command line
runs them. What they measured, and the history of the choices they led to, is in ``nms_gym/studies/README.md``.
"""
