"""Frames of the Roller Racer: the trace of P and a camera that follows it in jumps.

The pixels are drawn by the kernel (``BatchCore.render``); this module only keeps, per env,
the trace of the hinge P and where the camera looks. The camera stays put while P is in the
middle of the frame and re-centres on P when it leaves, so motion is visible on the frame.
"""

from __future__ import annotations

import numpy as np

from roller_racer import _core

#: Metres shown across a frame.
VIEW_WIDTH = 1.0
#: Frame size in pixels.
FRAME_SIZE = (480, 480)
#: Positions of P kept per env for the trace.
MAX_TRACE = 4096
#: The camera re-centres when P is farther than this fraction of the view from its centre.
RECENTER_FRACTION = 0.3


class TraceRenderer:
    """Trace and camera of ``num_envs`` envs, and frames drawn by the kernel. A renderer
    that is not ``enabled`` (an env without a render mode) holds no buffers and records
    nothing: the trace is 64 KiB per env."""

    def __init__(self, num_envs: int, enabled: bool, view_width: float = VIEW_WIDTH) -> None:
        self.num_envs = num_envs
        self.view_width = view_width
        self.enabled = enabled
        n = num_envs if enabled else 0
        self._trace = np.zeros((n, MAX_TRACE, 2))
        self._count = np.zeros(n, dtype=np.int64)
        self._center = np.zeros((n, 2))

    def reset(self, xy: np.ndarray, mask: np.ndarray | None = None) -> None:
        """Starts new traces at positions ``xy`` (n, 2) where ``mask`` is true."""
        if not self.enabled:
            return
        idx = np.arange(self.num_envs) if mask is None else np.flatnonzero(mask)
        self._trace[idx, 0] = xy[idx]
        self._count[idx] = 1
        self._center[idx] = xy[idx]

    def record(self, xy: np.ndarray) -> None:
        """Appends one position (n, 2) to every trace (the oldest half drops when full)."""
        if not self.enabled:
            return
        full = self._count >= MAX_TRACE
        if full.any():
            half = MAX_TRACE // 2
            self._trace[full, :half] = self._trace[full, MAX_TRACE - half :]
            self._count[full] = half
        self._trace[np.arange(self.num_envs), self._count] = xy
        self._count += 1
        far = np.abs(xy - self._center).max(axis=1) > RECENTER_FRACTION * self.view_width
        self._center[far] = xy[far]

    def frame(self, core: _core.BatchCore, index: int) -> np.ndarray:
        """The (height, width, 3) uint8 frame of env ``index``."""
        if not self.enabled:
            raise ValueError("this env has no render_mode: pass render_mode='rgb_array'")
        trace = np.ascontiguousarray(self._trace[index, : self._count[index]])
        cx, cy = self._center[index]
        w, h = FRAME_SIZE
        return core.render(index, trace, float(cx), float(cy), self.view_width, w, h)
