"""polfuse from Python: read PDAVIS recordings, fuse their events and frames into intensity, AoLP and
DoLP, and simulate recordings with exact ground truth. Arrays are NumPy arrays; errors raise
`polfuse.PolfuseError` with the message the command line would print.

    import polfuse
    out = polfuse.fuse("recording.aedat4", every_ms=50, methods=["frames", "cf"])
    out["cf"]["aolp"]       # float32, readouts x H/2 x W/2, radians
    out["t_us"]             # int64 readout times
"""
import numpy as _np

from ._polfuse import PolfuseError, fuse, info, read, simulate, __version__
from ._polfuse import Fuser as _Fuser


class Fuser(_Fuser):
    """Streaming fusion: `events(t, x, y, p)` and `frame(pixels, exposure_start_us, exposure_end_us)` in
    time order, `readout(t_us)` at any time. Arrays of any integer or boolean dtype are accepted."""

    def events(self, t, x, y, p):
        return super().events(_np.ascontiguousarray(t, dtype=_np.int64), _np.ascontiguousarray(x, dtype=_np.uint16),
                              _np.ascontiguousarray(y, dtype=_np.uint16), _np.ascontiguousarray(p, dtype=bool))

    def frame(self, pixels, exposure_start_us, exposure_end_us, bit_depth=10):
        return super().frame(_np.ascontiguousarray(pixels, dtype=_np.uint16), int(exposure_start_us),
                             int(exposure_end_us), bit_depth)


__all__ = ["Fuser", "PolfuseError", "fuse", "info", "read", "simulate", "__version__"]
