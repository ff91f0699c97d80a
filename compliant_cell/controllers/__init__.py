"""The controller services of an arm: the Cartesian impedance controller (paper section III-A)
and the joint-space hold, by name (:mod:`.registry`)."""
