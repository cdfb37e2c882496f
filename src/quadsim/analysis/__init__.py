"""Measuring and designing: step metrics, flights measured per channel,
linearisation at hover, gain tuning.
"""
