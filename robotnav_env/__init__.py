"""Robot navigation env (pymunk)."""
