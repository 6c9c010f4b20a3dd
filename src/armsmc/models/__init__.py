"""Arm descriptions and their equations of motion (SymPy, and the translation to CasADi)."""
