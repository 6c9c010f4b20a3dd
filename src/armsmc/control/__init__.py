"""Sliding surfaces and control laws, built symbolically with CasADi."""
