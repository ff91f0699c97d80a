"""The paper's experiments: episodes, demonstrations, sweeps, tables, the study and the
robustness run (the configurations A-F themselves are data in ``control.presets``)."""
