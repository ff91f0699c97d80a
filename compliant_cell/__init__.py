"""compliant-cell: a dual-arm Panda cell over Zenoh reproducing master-slave compliance."""

__version__ = "0.1.0"
