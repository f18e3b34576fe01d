"""Reproduce the paper's analyses: ``bcg paper --out DIR`` writes report.md, results.json, PNGs.

Yousefian et al., *Physiological Association between Limb Ballistocardiogram and Arterial
Blood Pressure Waveforms*, Sci Rep 2019. Modules:

- :mod:`~bcg_nodes.paper.reference` -- the paper's published numbers and the named beat
  features they are stated for;
- :mod:`~bcg_nodes.paper.study` -- the generated, standardised cohort and its steady beat;
- :mod:`~bcg_nodes.paper.analyses` -- the analyses, each returning its numbers;
- :mod:`~bcg_nodes.paper.figures` -- their figures;
- :mod:`~bcg_nodes.paper.report` -- the markdown report, every result beside the paper's;
- :mod:`~bcg_nodes.paper.reproduce` -- :func:`~bcg_nodes.paper.reproduce.run`, all of it in
  the paper's order, with progress.
"""
