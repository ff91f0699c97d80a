"""The paper's experiments: configurations A-F, episodes, sweeps and tables."""
