"""Every speed benchmark of the project, one module per what it measures (commands that print figures, never
timed tests):

- :mod:`~hrl_highway.benchmarks.simulation`: the scenarios and every stage's training env, single and batched,
  against stock highway-env (``hrl-highway bench-env``, ``make bench``);
- :mod:`~hrl_highway.benchmarks.training`: every stage's learner on its training vec env against plain SB3 A2C
  (``hrl-highway bench-train``), and the vec-env layouts (``hrl-highway bench-layouts``);
- :mod:`~hrl_highway.benchmarks.inference`: the frozen networks' NumpyPolicy against SB3's predict
  (``hrl-highway bench-inference``).
"""
