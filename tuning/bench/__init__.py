"""The table benchmark: optimisers over many seeds on a tabulated objective, scored by regret."""
