"""Pictures of the antagonistic joint for ``render_mode="rgb_array"`` (PAM-Joint-v0).

A frame (uint8, :data:`FRAME_SHAPE` = (400, 720, 3)) has two panels. Left: the joint to
scale in millimetres: both muscles hanging from one mount, each drawn at its length
``L_i = L0 - x_i`` (eq 1) and diameter ``sqrt(b^2 - L_i^2) / (n pi)`` and coloured by its
gauge pressure, their cables running down to either side of the pulley, and the link
with its mass at the angle theta (0 hanging down; muscle 1 on the right turns it
counter-clockwise), with the reference angle as a dashed line. Right: the tracking trace,
true angle theta and reference theta_D (degrees) over the last :data:`pam_gym.render.TRACE_S`
seconds. The trace is a :class:`pam_gym.render.TraceBuffer`, the frame rate
:data:`pam_gym.render.RENDER_FPS`, as PAM-Track-v0's; drawing uses matplotlib's Agg
canvas (no window, no global pyplot state).

``python -m pam_gym.joint_render --out docs/figures/joint_frame.png`` writes one frame as a
PNG (:func:`main`): PAM-Joint-v0 on a reference (default ``sine_0.5hz``) driven by a
registered joint controller (default ``pismc_joint``) from ``reset(seed=--seed)`` up to
the time ``--t`` (default 2 s), the frame :meth:`PAMJointEnv.render` returns then. It
refuses to overwrite an existing file.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from pam_gym.joint import JointParams

__all__ = ["FRAME_SHAPE", "JointRenderer", "joint_frame", "main"]

#: Shape of a frame: (height, width, RGB).
FRAME_SHAPE = (400, 720, 3)


class JointRenderer:
    """Draws frames of the joint (module docs).

    :param joint: the joint (geometry, pulley and the supply for the colour scale).
    :param trace_s: length of the tracking trace shown, s.
    """

    def __init__(self, joint: JointParams, trace_s: float = 2.0) -> None:
        import matplotlib
        from matplotlib import cm, colors
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
        from matplotlib.patches import Circle, Rectangle

        height, width, _ = FRAME_SHAPE
        dpi = 100
        self._fig = Figure(figsize=(width / dpi, height / dpi), dpi=dpi)
        FigureCanvasAgg(self._fig)
        self._trace_s = trace_s
        fig = self._fig
        self._ax_j = fig.add_axes((0.04, 0.2, 0.34, 0.7))
        ax_cb = fig.add_axes((0.06, 0.1, 0.3, 0.03))
        self._ax_t = fig.add_axes((0.47, 0.14, 0.5, 0.72))
        ax = self._ax_j
        ax.set_aspect("equal")
        ax.set_xticks([])
        ax.set_yticks([])
        self._cmap = matplotlib.colormaps["plasma"]
        self._norm = colors.Normalize(0.0, 1.0)
        self._muscles = [Rectangle((0.0, 0.0), 1.0, 1.0, ec="black", lw=0.8) for _ in range(2)]
        self._cables = [ax.plot([], [], color="0.3", lw=1.0)[0] for _ in range(2)]
        for m in self._muscles:
            ax.add_patch(m)
        self._mount = Rectangle((0.0, 0.0), 1.0, 8.0, color="0.35")
        ax.add_patch(self._mount)
        self._pulley = Circle((0.0, 0.0), 1.0, fc="0.75", ec="black", lw=0.8)
        ax.add_patch(self._pulley)
        (self._link,) = ax.plot([], [], color="0.15", lw=3.0, solid_capstyle="round")
        self._mass = Circle((0.0, 0.0), 9.0, color="0.2")
        ax.add_patch(self._mass)
        (self._ref_line,) = ax.plot([], [], ls="--", color="tab:green", lw=1.2)
        ax.set_title("joint (muscle 1 right, muscle 2 left)", fontsize=9)
        self._cbar = fig.colorbar(cm.ScalarMappable(norm=self._norm, cmap=self._cmap),
                                  cax=ax_cb, orientation="horizontal")
        self._cbar.set_label("gauge pressure (kPa)", fontsize=8)
        self._cbar.ax.tick_params(labelsize=7)
        ax = self._ax_t
        (self._line_ref,) = ax.plot([], [], color="tab:green", lw=1.5, ls="--",
                                    label="theta_D reference")
        (self._line_x,) = ax.plot([], [], color="tab:blue", lw=1.5, label="theta true")
        ax.set_xlabel("t (s)")
        ax.set_ylabel("angle (deg)")
        ax.grid(True, lw=0.4, alpha=0.6)
        ax.legend(loc="upper left", fontsize=8)
        ax.set_title("tracking", fontsize=9)
        self._title = fig.suptitle("", fontsize=8.5, family="monospace")
        self.set_joint(joint)

    def set_joint(self, joint: JointParams) -> None:
        """Use another joint's geometry (after a randomised reset)."""
        self._joint = joint
        m = joint.muscle
        r_mm, l_mm = joint.r * 1e3, joint.l * 1e3
        self._mount_y = m.L0 * 1e3 + 15.0
        half = max(30.0, r_mm + 20.0)
        self._mount.set_bounds(-half, self._mount_y, 2.0 * half, 8.0)
        self._pulley.set_radius(r_mm)
        ax = self._ax_j
        ax.set_xlim(-l_mm - 20.0, l_mm + 20.0)
        ax.set_ylim(-l_mm - 20.0, self._mount_y + 15.0)
        self._norm.vmax = (m.Ps - m.Patm) * 1e-3
        self._cbar.update_normal(self._cbar.mappable)
        lim = math.degrees(joint.theta_max) * 1.3
        self._ax_t.set_ylim(-lim, lim)

    def draw(self, t: float, theta: float, theta_ref: float, p1: float, p2: float,
             u1: float, u2: float, trace: np.ndarray) -> np.ndarray:
        """Draw one frame.

        :param t: time, s. :param theta: true angle, rad. :param theta_ref: reference, rad.
        :param p1, p2: true absolute pressures, Pa. :param u1, u2: the valve commands, V.
        :param trace: samples (n, 3) of t s, theta rad, theta_D rad.
        :return: the frame, uint8 :data:`FRAME_SHAPE`.
        """
        j = self._joint
        m = j.muscle
        r_mm, l_mm = j.r * 1e3, j.l * 1e3
        xs = (j.x0 + j.r * theta, j.x0 - j.r * theta)
        for side, muscle, cable, x, pressure in ((1.0, self._muscles[0], self._cables[0], xs[0],
                                                  p1),
                                                 (-1.0, self._muscles[1], self._cables[1], xs[1],
                                                  p2)):
            length = m.L0 - x  # eq 1
            d_mm = math.sqrt(max(m.b * m.b - length * length, 0.0)) / (m.n * math.pi) * 1e3
            bottom = self._mount_y - length * 1e3
            cx = side * r_mm
            muscle.set_bounds(cx - 0.5 * d_mm, bottom, d_mm, length * 1e3)
            muscle.set_facecolor(self._cmap(self._norm((pressure - m.Patm) * 1e-3)))
            cable.set_data([cx, cx], [bottom, 0.0])
        tip = (l_mm * math.sin(theta), -l_mm * math.cos(theta))
        self._link.set_data([0.0, tip[0]], [0.0, tip[1]])
        self._mass.set_center(tip)
        self._ref_line.set_data([0.0, l_mm * math.sin(theta_ref)],
                                [0.0, -l_mm * math.cos(theta_ref)])
        t_end = max(t, self._trace_s)
        self._ax_t.set_xlim(t_end - self._trace_s, t_end)
        if trace.shape[0]:
            self._line_x.set_data(trace[:, 0], np.degrees(trace[:, 1]))
            self._line_ref.set_data(trace[:, 0], np.degrees(trace[:, 2]))
        else:
            self._line_x.set_data([], [])
            self._line_ref.set_data([], [])
        self._title.set_text(
            f"t {t:6.3f} s  theta {math.degrees(theta):6.2f} deg  theta_D "
            f"{math.degrees(theta_ref):6.2f} deg  Pg {(p1 - m.Patm) * 1e-3:5.1f}/"
            f"{(p2 - m.Patm) * 1e-3:5.1f} kPa  u {u1:+4.2f}/{u2:+4.2f} V"
        )
        canvas = self._fig.canvas
        canvas.draw()
        return np.asarray(canvas.buffer_rgba())[:, :, :3].copy()

    def close(self) -> None:
        """Release the figure."""
        self._fig = None


def joint_frame(reference: str = "sine_0.5hz", controller: str = "pismc_joint", t_s: float = 2.0,
                fidelity: str = "lab", seed: int = 0) -> np.ndarray:
    """The frame of PAM-Joint-v0 at time ``t_s`` under ``controller`` (module docs).

    :param reference: a joint reference id (``pam_gym.joint_references``).
    :param controller: a registered controller that takes the joint's spaces
        (``pismc_joint``, ``pid_joint``, ...).
    :param t_s: simulated time of the frame, s, in (0, the reference's duration];
        rounded to whole control periods.
    :param fidelity: ``"lab"`` or ``"ideal"``. :param seed: the reset seed.
    :return: uint8 :data:`FRAME_SHAPE`.
    :raises ValueError: ``t_s`` outside the episode, an unknown reference or controller,
        or the joint left its range before ``t_s``.
    """
    import gymnasium as gym

    from pam_gym import controllers
    from pam_gym.registration import JOINT_ENV_ID

    env = gym.make(JOINT_ENV_ID, reference=reference, fidelity=fidelity,
                   render_mode="rgb_array")
    try:
        base = env.unwrapped
        ctrl = controllers.make(controller)
        obs, _ = env.reset(seed=seed)
        duration = base.reference.duration_s
        if not (isinstance(t_s, (int, float)) and 0.0 < t_s <= duration):
            raise ValueError(f"t = {t_s!r} s must be in (0, {duration:g}] s, the length of "
                             f"{reference!r}; pass e.g. --t 2.0")
        ctrl.reset(dt_s=base.dt, observation_space=env.observation_space,
                   action_space=env.action_space, u_max_v=float(base.joint.muscle.u_max))
        for _ in range(round(t_s * base.control_hz)):
            obs, _, terminated, _, info = env.step(ctrl.act(obs))
            if terminated:
                raise ValueError(f"{controller} on {reference}: the joint left its range at "
                                 f"t = {info['t']:.3f} s, before t = {t_s:g} s")
        return env.render()
    finally:
        env.close()


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m pam_gym.joint_render``: write one frame of the joint as a PNG (module
    docs). Exit 0, or 2 with a message naming the bad value."""
    parser = argparse.ArgumentParser(prog="python -m pam_gym.joint_render",
                                     description="Write a rendered frame of PAM-Joint-v0 "
                                                 "as a PNG.")
    parser.add_argument("--out", required=True, help="the PNG to write (must not exist)")
    parser.add_argument("--reference", default="sine_0.5hz", help="joint reference id")
    parser.add_argument("--controller", default="pismc_joint",
                        help="registered joint controller")
    parser.add_argument("--t", type=float, default=2.0, help="time of the frame, s")
    parser.add_argument("--fidelity", default="lab", choices=("lab", "ideal"))
    parser.add_argument("--seed", type=int, default=0, help="reset seed")
    args = parser.parse_args(argv)
    out = Path(args.out)
    if out.suffix.lower() != ".png":
        print(f"joint_render: --out {out} must end in .png", file=sys.stderr)
        return 2
    if out.exists() or out.is_symlink():
        print(f"joint_render: --out {out} exists; pass a new path (this command does not "
              "overwrite a file it did not create)", file=sys.stderr)
        return 2
    if not out.parent.is_dir():
        print(f"joint_render: --out {out}: the folder {out.parent} does not exist",
              file=sys.stderr)
        return 2
    try:
        frame = joint_frame(args.reference, args.controller, args.t, args.fidelity, args.seed)
    except ValueError as err:
        print(f"joint_render: {err}", file=sys.stderr)
        return 2
    from matplotlib import image

    image.imsave(out, frame)
    print(f"wrote {out} ({frame.shape[1]}x{frame.shape[0]} px): {args.controller} on "
          f"{args.reference}, t = {args.t:g} s, fidelity {args.fidelity}, seed {args.seed}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
