"""Finite elements of the main chassis beam with scikit-fem (thesis §3.2-§3.6, App. L-O)."""
