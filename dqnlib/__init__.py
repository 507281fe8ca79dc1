"""Deep Q-learning library."""
