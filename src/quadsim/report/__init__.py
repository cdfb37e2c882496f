"""What a person reads: figures, the reproduction of the seed report, the
published values, the files and summary of ``quadsim run``.
"""
