"""Curves: Bernstein algebra, absolute-time piecewise Bernstein trajectories, separation proofs."""
