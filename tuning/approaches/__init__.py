"""The approaches (average, single-task, random) behind one protocol."""
