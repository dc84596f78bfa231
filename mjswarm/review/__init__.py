"""Review of a mission: the trace it collects, its Rerun recording, the live view."""
