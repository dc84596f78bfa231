"""The tabulated objective: base-task missions flown once on a θ grid, replayed by campaigns."""
