"""polfuse from Python: read PDAVIS recordings, fuse their events and frames into intensity, AoLP and
DoLP, and simulate recordings with exact ground truth. Arrays are NumPy arrays; errors raise
`polfuse.PolfuseError` with the message the command line would print.

    import polfuse
    out = polfuse.fuse("recording.aedat4", every_ms=50, methods=["frames", "cf"])
    out["cf"]["aolp"]       # float32, readouts x H/2 x W/2, radians
    out["t_us"]             # int64 readout times
"""
from ._polfuse import PolfuseError, fuse, info, simulate, __version__

__all__ = ["PolfuseError", "fuse", "info", "simulate", "__version__"]
