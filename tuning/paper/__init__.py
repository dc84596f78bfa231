"""The paper's experiment: evaluation, reproduction, report, sweep, verification, regimes."""
