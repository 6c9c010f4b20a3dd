"""The closed loop as generated C: code generation, the compiled cache, rollouts, executors."""
