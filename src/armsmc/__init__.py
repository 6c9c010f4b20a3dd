"""armsmc: derive, verify and tune sliding-mode controllers for a 2-DOF robot arm."""

__version__ = "0.1.0"
