"""``stack_loop.png``: a piezo stack's quasi-static loop and the Prandtl–Ishlinskii model fitted to it.

One panel: the effective voltage (the stroke in volts of a linear stack) against the drive over the fit's
sweep, measured and fitted, with the linear stack for scale (``mslms identify`` on a scene with hysteresis).
"""

from __future__ import annotations

from pathlib import Path

from . import pyplot, save


def write_stack_loop_figure(comp, path: Path) -> Path:
    """Write the figure of a :class:`~mslms.piezo.compensation.Compensator` and return its path."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6.4, 5.0))
    v = comp.sweep_v
    ax.plot(v, v, color="0.6", lw=0.8, ls=":", label="linear stack")
    ax.plot(v, comp.sweep_y, lw=1.4, label=f"stack (loop {100 * comp.measured_width:.1f} % of the stroke wide)")
    ax.plot(v, comp.sweep_fit, lw=0.9, ls="--", label=f"fitted PI, {comp.thresholds.size} operators")
    ax.set_xlabel("drive, V")
    ax.set_ylabel("effective voltage (stroke of a linear stack), V")
    ax.set_title(
        f"quasi-static loop; inverse-PI compensation leaves {100 * comp.residual:.2g} % of the stroke "
        f"({100 * comp.uncompensated:.2g} % without)",
        fontsize=9,
    )
    ax.grid(True, lw=0.3, alpha=0.5)
    ax.legend(fontsize=8, loc="upper left")
    save(fig, path)
    return path
