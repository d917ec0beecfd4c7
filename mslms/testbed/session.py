"""One run session: the closed loop driven block by block, the controller armed as a run arms it, and one hook
between two blocks.

A :class:`RunSession` (:meth:`mslms.testbed.testbed.Testbed.session`) holds a run's plant and loop (the scene's
faults in), its gear-mesh generator, the scene's plant changes and, for the 3D view, followers: loops run
uncontrolled on the same excitation (the view's shadow, the live control-off baseline).  ``Testbed.run`` (and
through it ``compare`` and the sweeps) and :class:`mslms.viz.live.LiveSim` drive it the same way:

- :meth:`RunSession.switch_on` gives the controller the loop from the current tick, its watchdog armed from the
  control-off error (:meth:`RunSession.arm`: the mean square over every sensor and per sensor, the reference of
  the sensor health screening);
- :meth:`RunSession.advance` runs ticks in blocks, cut at the block boundaries: every ``BLOCK_TICKS`` since the
  last one (a bound on the generated inputs), at switch-on, at each plant change's tick and, with online
  identification, every ``SNAPSHOT_S`` from switch-on.  A caller's own chunks (the view's 10 ms) do not move
  them: the view supervises and changes its plant at the ticks a run would.

At each boundary, before the next block runs, the hook does, in this order:

1. with online identification, from the first boundary after switch-on: the actuator supervisor, the
   redesign of the model-based parts when due (every ``controller.online_refresh_s`` from switch-on; not once
   diverged), and the snapshot of the online model (kept by an :class:`~mslms.testbed.online_track.OnlineTrack`
   when the session records them: a run does, the view does not);
2. the scene's plant changes due by then, to the plant and to every follower alike (the shadow stays the
   current plant's baseline).

What the loop ran up to the boundary is thus supervised on the plant it ran on, and the next block runs on the
changed plant.  :meth:`RunSession.between_blocks` runs the hook at a tick of the caller's choosing: a run's
last snapshot, at its end.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator
from dataclasses import dataclass

import numpy as np

from ..signals.gearmesh import GearMeshBlock, GearMeshGenerator
from .loop import ClosedLoop, LoopRecord
from .online_track import SNAPSHOT_S, OnlineTrack


@dataclass(frozen=True, eq=False)
class Block:
    """One loop call of a session.

    Attributes
    ----------
    k0 : int
        The block's first tick (the session's count, from its start or its last :meth:`RunSession.reset`).
    m : int
        Ticks in the block.
    mesh : GearMeshBlock
        The excitation generated for it, at the physics rate (``m * divider`` samples).
    reference : ndarray, shape (m, R)
        Tachometer references at the control instants (computed whether or not a controller ran).
    record : LoopRecord
        The loop's records of the block.
    followers : tuple of LoopRecord
        Each follower's records of the same block, in the order the followers were given.
    """

    k0: int
    m: int
    mesh: GearMeshBlock
    reference: np.ndarray
    record: LoopRecord
    followers: tuple[LoopRecord, ...]


#: a restart after a divergence waits this long with the drive at zero (lightly damped modes ring down by
#: about e^-3 in it: the bench strut's 100 Hz, 5 % mode, the deck modes of the gearbox)
RESTART_HOLD_S = 0.1


class RunSession:
    """A run's loop driven block by block, with one hook between blocks (see the module docstring).

    Parameters
    ----------
    testbed : Testbed
        The scene's testbed: excitation inputs, tachometer references and ``controller.online_refresh_s``.
    loop : ClosedLoop
        Around the scene's plant (settled), the scene's faults in.
    gen : GearMeshGenerator
        At the loop's physics rate.
    changes : list of (int, Change)
        The scene's plant changes and the tick each is made at (targets checked).
    followers : sequence of ClosedLoop
        Loops run without a controller on each block's excitation; the plant changes are made to them too.
    record_online : bool
        Keep the online model's snapshots (:attr:`track`), as a run does.
    notify : callable, optional
        Called with one line per thing the hook did (a plant change made, an actuator isolated or taken back).

    Attributes
    ----------
    record_divider : int
        Monitor channels every ``record_divider`` ticks (1).
    weights_every : int
        With a controller on, the loop snapshots its weights every ``weights_every`` ticks from switch-on (0:
        none).
    on_block : callable, optional
        The loop's progress callback (the number of ticks done).
    made : set of str
        The names of the plant changes made so far (a :meth:`reset` does not undo them).
    track : OnlineTrack or None
        The online snapshots since the last switch-on, when recorded.
    restarts : list of dict
        Since the last switch-on, each time the controller was started again after a divergence
        (``controller.restarts``, with online identification only): ``diverged_tick``, ``reason``,
        ``restarted_tick`` (session ticks) and ``step_scale`` (the feedforward step then over the built one).
    """

    #: ticks per loop call at most: bounds the generated inputs, keeps Ctrl-C and the progress bar live
    BLOCK_TICKS = 4096

    def __init__(
        self,
        testbed,
        loop: ClosedLoop,
        gen: GearMeshGenerator,
        changes: list,
        followers=(),
        record_online: bool = False,
        notify: Callable[[str], None] | None = None,
    ):
        self.testbed = testbed
        self.loop = loop
        self.gen = gen
        self.changes = list(changes)
        self.followers = tuple(followers)
        self.record_online = record_online
        self.notify = notify
        self.divider = loop.divider
        # the run's own expression (physics rate / divider): its tick rules round this very value
        self.control_hz = (1.0 / loop.plant.dt) / self.divider
        self.snapshot_ticks = max(1, round(SNAPSHOT_S * self.control_hz))
        self.refresh_ticks = max(1, round(testbed.scene.controller.online_refresh_s * self.control_hz))
        self.record_divider = 1
        self.weights_every = 0
        self.on_block = None
        self.made: set[str] = set()
        self.ctrl = None
        self.track: OnlineTrack | None = None
        self.max_restarts = int(testbed.scene.controller.restarts)
        self.restart_hold_ticks = round(RESTART_HOLD_S * self.control_hz)
        self.restarts: list[dict] = []
        self._tick = 0
        self._on_tick = 0  # tick of the last switch-on: the supervision schedule counts from it
        self._next_refresh = 0
        self._block_start = 0  # tick of the last boundary
        self._pending = True  # the hook has not run at the boundary the session stands at
        self._last_hook = -1  # tick the hook last ran at (it runs once per tick)
        self._shaft_hz = math.nan  # shaft speed at the last block's last tick, Hz (the snapshots keep it)

    # ---- state -----------------------------------------------------------------------------------------
    @property
    def plant(self):
        return self.loop.plant

    @property
    def tick(self) -> int:
        """Ticks run since the start or the last :meth:`reset`."""
        return self._tick

    @property
    def supervising(self) -> bool:
        """A controller with online identification is switched on: the hook supervises it."""
        return self.ctrl is not None and self.ctrl.online.on

    def end_at(self, n: int) -> None:
        """The run ends at tick ``n``: the plant changes due at or after it fall outside and are dropped."""
        self.changes = [(k, c) for k, c in self.changes if k < n]

    # ---- the controller --------------------------------------------------------------------------------
    def arm(self, e_off: np.ndarray, ctrl=None) -> bool:
        """Give the watchdog of ``ctrl`` (the session's when None) the control-off error level.

        Parameters
        ----------
        e_off : ndarray, shape (n, L)
            Control-off error rows, sensor units: a run's are the second half of its control-off window.

        Returns
        -------
        bool
            False, and nothing armed, without rows (or without a controller); the watchdog then takes its
            level from its first window after the start and the sensor screening has no reference.
        """
        ctrl = self.ctrl if ctrl is None else ctrl
        e_off = np.asarray(e_off)
        if ctrl is None or e_off.shape[0] == 0:
            return False
        # floored: an all-zero window (a sensor that reads nothing) must still arm with a level > 0
        per_sensor = np.maximum(np.mean(e_off**2, axis=0), 1e-300)
        ctrl.arm_watchdog(max(float(np.mean(e_off**2)), 1e-300), per_sensor)
        return True

    def switch_on(self, ctrl, e_off: np.ndarray | None = None) -> None:
        """``ctrl`` drives the loop from the current tick, which becomes a block boundary; its watchdog armed
        from ``e_off`` (see :meth:`arm`) when given.  The supervision schedule restarts here.  ``ctrl`` None:
        control stays off from here (a run of the controller ``off``: only the boundary)."""
        if ctrl is not None and e_off is not None:
            self.arm(e_off, ctrl)
        self.ctrl = ctrl
        self._on_tick = self._tick
        self.restarts = []
        self._next_refresh = self._tick + self.refresh_ticks
        self.track = OnlineTrack(ctrl, self.control_hz) if self.record_online and self.supervising else None
        self._boundary()

    def switch_off(self) -> None:
        """No controller from the current tick on (the loop's drive goes to zero after its delay)."""
        self.ctrl = None

    def reset(self) -> None:
        """Back to tick 0 (the 3D view's reset): every plant to its settled state with zero drive, the loops
        and the generator restarted, the controller switched off (switch it on again, reset by the caller).
        The plant changes made stay made."""
        for loop in (self.loop, *self.followers):
            plant = loop.plant
            plant.set_state(plant.settled_state)
            plant.data.ctrl[:] = 0.0
            loop.reset()
        self.gen.reset()
        self.ctrl = None
        self._tick = 0
        self._last_hook = -1
        self._boundary()

    # ---- running -----------------------------------------------------------------------------------------
    def advance(self, n: int) -> Iterator[Block]:
        """Run the next ``n`` ticks, one :class:`Block` per loop call, yielded as each is done; the hook runs at
        each boundary before the block after it (so not at the last tick: see :meth:`between_blocks`)."""
        end = self._tick + n
        while self._tick < end:
            if self._pending:
                self._between()
            boundary = self._next_boundary()
            block = self._block(min(end, boundary) - self._tick)
            if self._tick == boundary:
                self._boundary()
            yield block

    def between_blocks(self) -> None:
        """Make the current tick a block boundary and run the hook there now (once per tick): what a run does
        after its last block, for its last snapshot."""
        self._boundary()
        self._between()

    def _boundary(self) -> None:
        self._block_start = self._tick
        self._pending = True

    def _next_boundary(self) -> int:
        """The first block boundary after the current tick."""
        t = self._tick
        nxt = self._block_start + self.BLOCK_TICKS
        for k, c in self.changes:
            if k > t and c.name not in self.made:
                nxt = min(nxt, k)
        if self.supervising:
            s = self.snapshot_ticks
            nxt = min(nxt, self._on_tick + ((t - self._on_tick) // s + 1) * s)
        return nxt

    def _block(self, m: int) -> Block:
        """Ticks ``tick .. tick + m``: their excitation and references generated, run by the loop (with the
        controller when one is on) and by every follower."""
        ctrl, testbed = self.ctrl, self.testbed
        mesh = self.gen.next(m * self.divider)
        excitation = testbed.excitation_input(self.loop.plant, mesh.force_n)
        reference = testbed.references(mesh.shaft_angle_rad)
        record = self.loop.run(
            m,
            excitation=excitation,
            reference=reference if ctrl is not None else None,
            controller=ctrl,
            record_divider=self.record_divider,
            on_block=self.on_block,
            weights_every=self.weights_every,
            weights_origin=self._on_tick,
        )
        followers = tuple(f.run(m, excitation=excitation) for f in self.followers)
        block = Block(self._tick, m, mesh, reference, record, followers)
        self._tick += m
        self._shaft_hz = float(mesh.shaft_hz[-1])  # the physics step of the block's last control instant
        return block

    # ---- the hook ------------------------------------------------------------------------------------------
    def _between(self) -> None:
        """The hook at the current tick: supervision (online identification), then the plant changes due."""
        self._pending = False
        t = self._tick
        if t == self._last_hook:
            return
        self._last_hook = t
        if self.supervising and t > self._on_tick:
            self._supervise(t)
        self._make_changes(t)

    def _supervise(self, t: int) -> None:
        """A restart after a divergence when one is due, then actuator and sensor supervision, the redesign
        when due and the snapshot, from the online model as it is now."""
        ctrl, track = self.ctrl, self.track
        self._restart(t)
        events = ctrl.supervise_actuators()
        if track is not None:
            track.supervised(t, events)
        for m, what in events:
            self._note(f"actuator {self.plant.actuator_names[m]} {'isolated' if what == 'isolate' else 'taken back'}")
        for l, gain_db in ctrl.supervise_sensors():
            self._note(f"sensor {self.plant.error_names[l]} isolated: its gain changed by {gain_db:+.1f} dB")
        ctrl.normalise_steps()  # after the supervisors: the gains of the sensors and actuators in service
        if t >= self._next_refresh and not ctrl.diverged:
            outcome = ctrl.refresh_from_online()
            if track is not None:
                track.refreshed(t, outcome)
            # the next one on the schedule's grid after t (a late boundary does not shift the grid)
            r = self.refresh_ticks
            self._next_refresh += r * max(1, math.ceil((t - self._next_refresh + 1) / r))
        if track is not None:
            track.snapshot(t, self._shaft_hz)

    def _restart(self, t: int) -> None:
        """A controller the watchdog stopped starts again (re-identifying as it goes), at the first snapshot
        tick after the stop (the schedule's grid, so a run cut into other chunks restarts at the same tick),
        ``max_restarts`` times at most; the stop after the last one stays."""
        ctrl = self.ctrl
        if not ctrl.diverged or len(self.restarts) >= self.max_restarts or (t - self._on_tick) % self.snapshot_ticks:
            return
        if t - (self._on_tick + ctrl.divergence.index) < self.restart_hold_ticks:
            return  # the structure still rings from the drive that diverged: the watchdog would stop it at once
        d = ctrl.restart_after_divergence()
        if d is None:
            return
        self.restarts.append(
            {
                "diverged_tick": self._on_tick + d.index,
                "reason": d.reason,
                "restarted_tick": t,
                "step_scale": ctrl.step_scale,
            }
        )
        fs = self.control_hz
        self._note(
            f"{ctrl.name} diverged at {(self._on_tick + d.index) / fs:.3f} s ({d.reason}); started again at "
            f"{t / fs:.3f} s, re-identifying, step x{ctrl.step_scale:g} (restart {len(self.restarts)} of "
            f"{self.max_restarts})"
        )

    def _make_changes(self, t: int) -> None:
        """The plant changes due at or before ``t`` not made yet, to every loop's plant, between two ticks."""
        due = [c for k, c in self.changes if k <= t and c.name not in self.made]
        if not due:
            return
        for loop in (self.loop, *self.followers):
            for c in due:
                loop.plant.apply_change(c.what, c.target, c.scale)
            loop.refresh_model()
        for c in due:
            self.made.add(c.name)
            self._note(
                f"plant change {c.name}: {c.what} of {c.target or 'all'} x{c.scale:g} at {t / self.control_hz:.2f} s"
            )

    def _note(self, line: str) -> None:
        if self.notify is not None:
            self.notify(line)
