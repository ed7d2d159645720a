"""evacgym: reinforcement learning and optimisation for safer, faster building evacuations."""

__version__ = "0.1.0"
