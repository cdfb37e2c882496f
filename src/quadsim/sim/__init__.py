"""Flying: model options, scenarios, run specifications, ``simulate``, batches,
the reference integrator and results.
"""
