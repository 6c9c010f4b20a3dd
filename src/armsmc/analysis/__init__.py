"""What is computed from a closed loop: the Lyapunov audits, metrics, statistics."""
