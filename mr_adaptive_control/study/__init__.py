"""
Studies: many offline runs of the strategies, evaluated by benchmark criteria.

A study runs the strategies over suites of records, amplitudes, damper models and model
errors, evaluates each run in the form of the structural-control benchmark problems (criteria
normalised by the uncontrolled structure on the same record and amplitude), and summarises
them over the records as tables and figures.
"""
