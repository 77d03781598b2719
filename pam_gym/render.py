"""Pictures of the rig for ``render_mode="rgb_array"`` and ``"human"``.

A frame has two panels. Left: the muscle to scale, hanging from its mount, its length
``L = L0 - x`` (eq 1) and diameter ``D = sqrt(b^2 - L^2) / (n pi)`` (the braid geometry
behind eq 2) drawn in millimetres, coloured by the gauge pressure, with the payload at
its free end and a dashed line where the reference wants that end. Right: the tracking
trace, true contraction x and reference x_D (mm) over the last few seconds.

Drawing uses matplotlib's Agg canvas (no window, no global pyplot state) for
``rgb_array``; ``human`` draws the same figure in a pyplot window. The env keeps the
trace in a :class:`TraceBuffer` that it updates in ``step`` only when a render mode is
set.
"""

from __future__ import annotations

import math
import warnings

import numpy as np

from pam_gym.params import PAMParams

__all__ = ["TraceBuffer", "TrackRenderer", "RENDER_FPS", "TRACE_S"]

#: Frames per second a video of the env is played at (``metadata["render_fps"]``).
RENDER_FPS = 50
#: Length of the tracking trace a frame draws, s.
TRACE_S = 2.0


class TraceBuffer:
    """A ring buffer of (t s, x m, x_D m) samples, the last ``capacity`` steps.

    :param capacity: samples kept, e.g. 2 s at the control rate.
    """

    def __init__(self, capacity: int) -> None:
        if capacity < 1:
            raise ValueError(f"trace capacity = {capacity} must be >= 1 sample")
        self._data = np.zeros((capacity, 3))
        self._next = 0
        self._count = 0

    def clear(self) -> None:
        """Forget every sample."""
        self._next = 0
        self._count = 0

    def push(self, t: float, x: float, x_ref: float) -> None:
        """Append one sample. :param t: time, s. :param x: contraction, m.
        :param x_ref: reference, m."""
        row = self._data[self._next]
        row[0] = t
        row[1] = x
        row[2] = x_ref
        self._next = (self._next + 1) % self._data.shape[0]
        if self._count < self._data.shape[0]:
            self._count += 1

    def samples(self) -> np.ndarray:
        """The kept samples in time order, array (n, 3): t s, x m, x_D m."""
        cap = self._data.shape[0]
        if self._count < cap:
            return self._data[: self._count].copy()
        return np.roll(self._data, -self._next, axis=0)


class TrackRenderer:
    """Draws frames of the rig (module docs).

    :param params: the plant (geometry and supply pressure for the colour scale).
    :param human: draw into a pyplot window instead of an off-screen canvas.
    :param width_px, height_px: frame size, pixels.
    :param trace_s: length of the tracking trace shown, s.
    """

    def __init__(
        self,
        params: PAMParams,
        human: bool = False,
        width_px: int = 720,
        height_px: int = 400,
        trace_s: float = TRACE_S,
    ) -> None:
        import matplotlib
        from matplotlib import cm, colors
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
        from matplotlib.patches import Rectangle

        dpi = 100
        size = (width_px / dpi, height_px / dpi)
        if human:
            import matplotlib.pyplot as plt

            self._fig = plt.figure(figsize=size, dpi=dpi)
        else:
            self._fig = Figure(figsize=size, dpi=dpi)
            FigureCanvasAgg(self._fig)
        self._human = human
        self._shown = False
        self._trace_s = trace_s
        self._params = params
        fig = self._fig
        self._ax_m = fig.add_axes((0.08, 0.24, 0.24, 0.62))
        ax_cb = fig.add_axes((0.06, 0.12, 0.28, 0.03))
        self._ax_t = fig.add_axes((0.44, 0.14, 0.53, 0.72))

        L0_mm = params.L0 * 1e3
        ax = self._ax_m
        ax.set_xlim(-35.0, 35.0)
        ax.set_ylim(-(L0_mm + 40.0), 12.0)
        ax.set_aspect("equal")
        ax.set_xticks([])
        ax.set_ylabel("mm below the mount")
        ax.add_patch(Rectangle((-30.0, 0.0), 60.0, 8.0, color="0.35"))  # the mount
        self._norm = colors.Normalize(0.0, (params.Ps - params.Patm) * 1e-3)
        self._cmap = matplotlib.colormaps["plasma"]
        self._muscle = Rectangle((-10.0, -L0_mm), 20.0, L0_mm, ec="black", lw=0.8)
        self._mass = Rectangle((-14.0, -L0_mm - 16.0), 28.0, 16.0, color="0.2")
        ax.add_patch(self._muscle)
        ax.add_patch(self._mass)
        (self._ref_line,) = ax.plot([-30.0, 30.0], [-L0_mm, -L0_mm], ls="--", color="tab:green",
                                    lw=1.2)
        ax.set_title("muscle", fontsize=9)
        cbar = fig.colorbar(cm.ScalarMappable(norm=self._norm, cmap=self._cmap), cax=ax_cb,
                            orientation="horizontal")
        cbar.set_label("gauge pressure (kPa)", fontsize=8)
        cbar.ax.tick_params(labelsize=7)

        ax = self._ax_t
        (self._line_ref,) = ax.plot([], [], color="tab:green", lw=1.5, ls="--",
                                    label="x_D reference")
        (self._line_x,) = ax.plot([], [], color="tab:blue", lw=1.5, label="x true")
        ax.set_xlabel("t (s)")
        ax.set_ylabel("contraction (mm)")
        ax.set_ylim(-2.0, 40.0)
        ax.grid(True, lw=0.4, alpha=0.6)
        ax.legend(loc="upper left", fontsize=8)
        ax.set_title("tracking", fontsize=9)
        self._title = fig.suptitle("", fontsize=10, family="monospace")

    def draw(
        self,
        t: float,
        x: float,
        x_ref: float,
        pressure: float,
        voltage: float,
        trace: np.ndarray,
    ) -> np.ndarray | None:
        """Draw one frame.

        :param t: time, s. :param x: true contraction, m. :param x_ref: reference, m.
        :param pressure: true absolute chamber pressure, Pa.
        :param voltage: the valve command applied, V.
        :param trace: samples (n, 3) of t s, x m, x_D m (from :class:`TraceBuffer`).
        :return: the frame, uint8 (height, width, 3); None in human mode.
        """
        p = self._params
        L = p.L0 - x  # eq 1
        diameter = math.sqrt(max(p.b * p.b - L * L, 0.0)) / (p.n * math.pi)
        L_mm, d_mm = L * 1e3, diameter * 1e3
        pg_kpa = (pressure - p.Patm) * 1e-3
        self._muscle.set_bounds(-0.5 * d_mm, -L_mm, d_mm, L_mm)
        self._muscle.set_facecolor(self._cmap(self._norm(pg_kpa)))
        self._mass.set_y(-L_mm - 16.0)
        y_ref = -(p.L0 - x_ref) * 1e3
        self._ref_line.set_ydata([y_ref, y_ref])

        t_end = max(t, self._trace_s)
        self._ax_t.set_xlim(t_end - self._trace_s, t_end)
        if trace.shape[0]:
            self._line_x.set_data(trace[:, 0], trace[:, 1] * 1e3)
            self._line_ref.set_data(trace[:, 0], trace[:, 2] * 1e3)
        else:
            self._line_x.set_data([], [])
            self._line_ref.set_data([], [])
        self._title.set_text(
            f"t = {t:6.3f} s   x = {x * 1e3:6.2f} mm   x_D = {x_ref * 1e3:6.2f} mm   "
            f"Pg = {pg_kpa:6.1f} kPa   u = {voltage:+5.2f} V"
        )
        if self._human:
            import matplotlib.pyplot as plt

            if not self._shown:
                with warnings.catch_warnings():  # a headless backend cannot show a window
                    warnings.simplefilter("ignore", UserWarning)
                    plt.show(block=False)
                self._shown = True
            self._fig.canvas.draw_idle()
            self._fig.canvas.flush_events()
            return None
        canvas = self._fig.canvas
        canvas.draw()
        return np.asarray(canvas.buffer_rgba())[:, :, :3].copy()

    def set_params(self, params: PAMParams) -> None:
        """Use another plant's geometry (after a randomised reset)."""
        self._params = params

    def close(self) -> None:
        """Release the figure."""
        if self._human:
            import matplotlib.pyplot as plt

            plt.close(self._fig)
        self._fig = None
