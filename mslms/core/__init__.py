"""Core helpers every layer may use: argument validation and atomic file writes (numpy only, nothing heavy)."""
