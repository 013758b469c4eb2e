"""Report of an impact-factor study: the paper's Tables 4-5 and Figures 5-17, findings, one HTML page.

:func:`write_report` turns the long-format rows of a study (:func:`study_rows.rows_of`, one row per
run and response) into, in the output folder:

* ``table4.md`` (effect of damping), with runs of unilateral contact ``table4_contact.md`` (Table 4
  of both contact laws side by side), ``table5.md`` (effect of length of train),
  ``table_models.md`` (effect of train model) and, when several solution methods were run,
  ``table_methods.md`` (largest difference of impact factor between methods);
* ``fig05.png`` ... ``fig17.png`` (impact factor against speed, styled like the paper's figures,
  the paper's published maxima of Tables 4 and 5 in red where it gives them, and a second panel of
  the curves a dominant one flattens, e.g. the damped cases beside the undamped resonance),
  ``impact_along_deck.png`` (maximum impact factor per section and cable) and, when several
  methods were run, ``fig_methods.png``;
* ``findings.json``: the paper's statements of section 5, each checked against our numbers;
* ``report.html``: one self-contained page linking all of the above; it counts every run of the
  study, per contact law and method (``findings.json``'s ``runs``).

Each table and figure uses one solution method: ``coupled`` when present, else the first method
present (in the order of :data:`layout.METHOD_ORDER`); the captions say which. The maximum impact
factor of a curve is the largest finite value over the speeds run (NaN values are ignored), and its
speed is the first speed where it occurs.

Modules: :mod:`.layout` (configurations, sections, figure specifications, wording), :mod:`.data`
(the rows indexed by curve), :mod:`.tables`, :mod:`.figures`, :mod:`.findings`, :mod:`.page`
(``report.html``) and :mod:`.writer` (the entry point).
"""
from __future__ import annotations

from .layout import MODEL_RESPONSES, TABLE4_PAPER, TABLE5_PAPER
from .writer import write_report

__all__ = ["MODEL_RESPONSES", "TABLE4_PAPER", "TABLE5_PAPER", "write_report"]
