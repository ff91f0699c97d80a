"""The controller services of an arm: the Cartesian impedance controller (paper section III-A;
its decisions without I/O in :mod:`.follower`, the service in :mod:`.impedance`) and the
joint-space hold, by name (:mod:`.registry`)."""
