"""The paper's experiments: episodes, demonstrations, sweeps, tables, the study and the
robustness run (the configurations A-F themselves are data in ``control.presets``)."""

#: How long a given Dask scheduler may have no worker before a run gives up (s; ``--worker-timeout``
#: of the commands that run episodes on Dask). Here rather than in :mod:`.pool`: the ``cell``
#: command's flags show it without importing the episode machinery.
WORKER_TIMEOUT_S = 60.0
