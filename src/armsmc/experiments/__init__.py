"""Whole experiments: the paper reproduction, campaigns, tuner comparisons, benchmarks."""
