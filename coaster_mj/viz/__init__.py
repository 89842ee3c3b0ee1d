"""Plots and rerun replay of rides and beam results."""
