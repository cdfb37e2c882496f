"""Plain-Python helpers every layer may use: argument checks and atomic file writes.
Private; imports nothing else of quadsim.
"""
