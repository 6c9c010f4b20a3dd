"""Gain tuning: GWO/EGWO, the gradient polish, peer optimisers, and `armsmc tune`."""
