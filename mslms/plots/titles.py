"""The title line every run figure starts with (the run figures and the plant-change figure share it)."""

from __future__ import annotations


def figure_title(summary: dict, result=None) -> str:
    """``SCENE: controller NAME``, and when the run diverged, where and why.

    Parameters
    ----------
    summary : dict
        ``mslms.testbed.evaluate.summarize(result)``.
    result : SimResult, optional
        Fills in what an older summary lacks, and the divergence's time after switch-on.
    """
    scene = summary.get("scene") or (result.scene.get("scene", {}).get("name") if result is not None else "?")
    ctrl = summary.get("controller") or (result.controller if result is not None else "?")
    title = f"{scene}: controller {ctrl}"
    if summary.get("diverged"):
        div = summary.get("divergence") or {}
        when = f"t = {div.get('time_s')} s"
        if result is not None and result.divergence_index is not None:
            when += f" of the run, {(result.divergence_index - result.n_off) / result.control_hz:.3f} s after switch-on"
        title += f"  (DIVERGED at {when}: {div.get('reason')})"
    return title
