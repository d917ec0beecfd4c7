"""Named access to a MuJoCo model of the testbed.

Control actuators, excitation channels and sensors are resolved by name once, to slices where they are
contiguous (a slice read/write is several times cheaper than a fancy index in the per-step loop).  Sensor
names take a component suffix: ``foot0_acc:z`` is the z component of a 3-axis sensor in its site frame
(along the strut).  Readings are the dynamic part: the value at the settled state is subtracted (an
accelerometer reads +g at rest).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

_AXES = {"x": 0, "y": 1, "z": 2}
_JOINT_DOFS = {0: 6, 1: 3, 2: 1, 3: 1}  # mjtJoint: free, ball, slide, hinge


class PlantError(ValueError):
    """A model file or a name in the scene that does not fit the model."""


def _index(idx: list[int]):
    """A slice when ``idx`` is an arithmetic progression with positive step, else an index array."""
    if len(idx) == 1:
        return slice(idx[0], idx[0] + 1)
    step = idx[1] - idx[0]
    if step > 0 and all(b - a == step for a, b in itertools.pairwise(idx)):
        return slice(idx[0], idx[-1] + 1, step)
    return np.asarray(idx)


@dataclass(frozen=True)
class PlantChannels:
    """Index views of a plant's channels (slices or index arrays into ``ctrl`` / ``sensordata``).

    ``error_rest`` and ``monitor_rest`` (L,), (P,) are the sensor readings at the settled state: the static
    part subtracted to give the dynamic part.
    """

    actuators: slice | np.ndarray
    excitation: slice | np.ndarray
    error: slice | np.ndarray
    monitor: slice | np.ndarray
    error_rest: np.ndarray
    monitor_rest: np.ndarray


class MujocoPlant:
    """A compiled model with its control, excitation and sensor channels.

    Parameters
    ----------
    model_path : path
    actuators : list of str
        Control actuators (M), in controller order.
    error_sensors, monitor_sensors : list of str
        ``name`` or ``name:x|y|z``; the error sensors (L) feed the controller.
    excitation_channels : list of str
        Actuators that carry the gear-mesh excitation.
    excitation_gains : list of float
        Each channel's value per unit of the scalar mesh force.
    mass_scale, stiffness_scale : float
        Multiply every body mass/inertia, and every tendon/joint stiffness (plant-mismatch studies).
    """

    def __init__(
        self,
        model_path,
        actuators,
        error_sensors,
        monitor_sensors=(),
        excitation_channels=(),
        excitation_gains=(),
        mass_scale: float = 1.0,
        stiffness_scale: float = 1.0,
    ):
        path = Path(model_path)
        if not path.exists():
            raise PlantError(f"{path}: no such model file")
        try:
            self.model = mujoco.MjModel.from_xml_path(str(path))
        except ValueError as exc:
            raise PlantError(f"{path}: {exc}") from None
        self.path = path
        m = self.model
        if mass_scale != 1.0:
            m.body_mass[:] *= mass_scale
            m.body_inertia[:] *= mass_scale
        if stiffness_scale != 1.0:
            m.tendon_stiffness[:] *= stiffness_scale
            m.jnt_stiffness[:] *= stiffness_scale
        self.data = mujoco.MjData(m)
        if mass_scale != 1.0:  # the mass matrix comes from constants derived at compile time: derive them again
            mujoco.mj_setConst(m, self.data)
        self.actuator_names = list(actuators)
        self.error_names = list(error_sensors)
        self.monitor_names = list(monitor_sensors)
        self.excitation_names = list(excitation_channels)
        act_ids = [self._actuator(n, "actuators") for n in actuators]
        self._act = _index(act_ids)
        exc_ids = [self._actuator(n, "excitation_channels") for n in excitation_channels]
        self._exc = _index(exc_ids) if exc_ids else slice(0, 0)
        self.excitation_gains = np.asarray(excitation_gains, dtype=float)
        self._err = _index([self._sensor(n, "error_sensors") for n in error_sensors])
        self._mon = (
            _index([self._sensor(n, "monitor_sensors") for n in monitor_sensors]) if monitor_sensors else slice(0, 0)
        )
        lim = m.actuator_ctrlrange[act_ids]
        limited = m.actuator_ctrllimited[act_ids].astype(bool)
        self.drive_limits = (float(lim[:, 0].max()), float(lim[:, 1].min())) if limited.all() else None
        # each actuator's range (V) and its amplifier's first-order time constant (s; 0: no filter dynamics)
        self.actuator_ranges = np.where(limited[:, None], lim, [[-np.inf, np.inf]])
        filt = np.isin(m.actuator_dyntype[act_ids], [mujoco.mjtDyn.mjDYN_FILTER, mujoco.mjtDyn.mjDYN_FILTEREXACT])
        self.actuator_poles_s = np.where(filt, m.actuator_dynprm[act_ids, 0], 0.0)
        self.dt = float(m.opt.timestep)
        self._err_rest = np.zeros(len(self.error_names))
        self._mon_rest = np.zeros(len(self.monitor_names))
        self.settled_state: np.ndarray | None = None

    # ---- names ---------------------------------------------------------------------------------------
    def _actuator(self, name: str, key: str) -> int:
        i = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_ACTUATOR, name)
        if i < 0:
            valid = [self.model.actuator(k).name for k in range(self.model.nu)]
            raise PlantError(f"plant.{key}: no actuator {name!r} in {self.path.name}; valid: {', '.join(valid)}")
        return i

    def _sensor(self, spec: str, key: str) -> int:
        name, _, axis = spec.partition(":")
        i = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_SENSOR, name)
        if i < 0:
            valid = [self.model.sensor(k).name for k in range(self.model.nsensor)]
            raise PlantError(f"plant.{key}: no sensor {name!r} in {self.path.name}; valid: {', '.join(valid)}")
        adr, dim = int(self.model.sensor_adr[i]), int(self.model.sensor_dim[i])
        if not axis:
            if dim != 1:
                raise PlantError(f"plant.{key}: sensor {name!r} has {dim} components; name one, e.g. {name}:z")
            return adr
        if axis not in _AXES or _AXES[axis] >= dim:
            raise PlantError(
                f"plant.{key}: {spec!r}: component must be one of {', '.join(list(_AXES)[:dim])} for this sensor"
            )
        return adr + _AXES[axis]

    # ---- state ---------------------------------------------------------------------------------------
    @property
    def n_act(self) -> int:
        return len(self.actuator_names)

    @property
    def n_err(self) -> int:
        return len(self.error_names)

    def settle(self, duration_s: float) -> None:
        """Run with zero drive and excitation for ``duration_s`` (at least one step), then record the
        rest readings that :meth:`error` and :meth:`monitor` subtract, and the settled state."""
        d = self.data
        d.ctrl[:] = 0.0
        mujoco.mj_step(self.model, d, nstep=max(1, round(duration_s / self.dt)))
        mujoco.mj_forward(self.model, d)
        self._err_rest = d.sensordata[self._err].copy()
        self._mon_rest = d.sensordata[self._mon].copy()
        self.settled_state = self.get_state()

    def get_state(self) -> np.ndarray:
        spec = mujoco.mjtState.mjSTATE_INTEGRATION
        s = np.empty(mujoco.mj_stateSize(self.model, spec))
        mujoco.mj_getState(self.model, self.data, s, spec)
        return s

    def set_state(self, state: np.ndarray) -> None:
        mujoco.mj_setState(self.model, self.data, state, mujoco.mjtState.mjSTATE_INTEGRATION)
        mujoco.mj_forward(self.model, self.data)

    # ---- channels ------------------------------------------------------------------------------------
    @property
    def channels(self) -> PlantChannels:
        """Where the named channels sit in ``data.ctrl`` and ``data.sensordata``, and the settled sensor
        readings: what a closed loop needs to drive and sample the plant without per-step name lookups."""
        return PlantChannels(
            actuators=self._act,
            excitation=self._exc,
            error=self._err,
            monitor=self._mon,
            error_rest=self._err_rest,
            monitor_rest=self._mon_rest,
        )

    def error(self) -> np.ndarray:
        """Dynamic part of the error sensors (L,)."""
        return self.data.sensordata[self._err] - self._err_rest

    def monitor(self) -> np.ndarray:
        """Dynamic part of the monitor sensors (P,)."""
        return self.data.sensordata[self._mon] - self._mon_rest

    # ---- changes of the running plant ---------------------------------------------------------------
    def change_targets(self, what: str, target: str) -> list[int]:
        """The model indices a change of ``what`` (``mass``, ``stiffness``, ``damping``, ``actuator_gain``)
        on ``target`` acts on (``""``: all of them).  Raises PlantError naming the valid targets."""
        m = self.model
        if what == "mass":
            names = [m.body(i).name for i in range(1, m.nbody)]  # the world body has no mass
            ids = list(range(1, m.nbody))
        elif what in ("stiffness", "damping"):
            names = [m.tendon(i).name for i in range(m.ntendon)] + [m.joint(i).name for i in range(m.njnt)]
            ids = list(range(m.ntendon + m.njnt))  # tendons first, then joints
        elif what == "actuator_gain":
            ids = self.actuator_ids(self.actuator_names)
            names = list(self.actuator_names)
        else:
            raise PlantError(f"change of {what!r}: must be one of mass, stiffness, damping, actuator_gain")
        if not target:
            return ids
        if target not in names:
            raise PlantError(f"changes: no {what} target {target!r} in {self.path.name}; valid: {', '.join(names)}")
        return [ids[names.index(target)]]

    def apply_change(self, what: str, target: str, scale: float) -> None:
        """Multiply the ``what`` of ``target`` by ``scale`` in the running model (between steps; the state
        is kept).  A mass change recomputes the constants the mass matrix is built from."""
        m = self.model
        ids = self.change_targets(what, target)
        if what == "mass":
            m.body_mass[ids] *= scale
            m.body_inertia[ids] *= scale
            mujoco.mj_setConst(m, mujoco.MjData(m))  # on a scratch MjData: this one keeps its state
        elif what in ("stiffness", "damping"):
            nt = m.ntendon
            tend = [i for i in ids if i < nt]
            jnt = [i - nt for i in ids if i >= nt]
            if what == "stiffness":
                m.tendon_stiffness[tend] *= scale
                m.jnt_stiffness[jnt] *= scale
            else:
                m.tendon_damping[tend] *= scale
                for j in jnt:
                    a, n = int(m.jnt_dofadr[j]), _JOINT_DOFS[int(m.jnt_type[j])]
                    m.dof_damping[a : a + n] *= scale
        else:
            m.actuator_gainprm[ids, 0] *= scale

    # ---- linearisation -------------------------------------------------------------------------------
    def linearize(self, eps: float = 1e-6):
        """Discrete linearisation about the current state (``mjd_transitionFD``, centred differences).

        Returns
        -------
        A, B, C, D : ndarray
            x+ = A x + B u, y = C x + D u with x = [dq, qvel, act] (2 nv + na), u all nu actuators,
            y all sensor values.
        """
        m = self.model
        nx, nu, ns = 2 * m.nv + m.na, m.nu, m.nsensordata
        A, B = np.zeros((nx, nx)), np.zeros((nx, nu))
        C, D = np.zeros((ns, nx)), np.zeros((ns, nu))
        mujoco.mjd_transitionFD(m, self.data, eps, True, A, B, C, D)
        mujoco.mj_forward(m, self.data)  # finite differencing leaves sensordata at a perturbed evaluation
        return A, B, C, D

    def linearize_continuous(self, eps: float = 1e-6):
        """Continuous-time linearisation of the model's equations about the current state, independent of
        the integrator and the time step (centred differences of ``mj_forward``).

        The state's time derivative is [qvel, qacc, act_dot]; the sensors are read where ``mj_forward`` reads
        them.  Actuators marked ``actearly`` have their force computed from the activation itself here
        (``actearly`` is a property of the discrete step: the force from the activation one step ahead).

        Returns
        -------
        A, B, C, D : ndarray
            dx/dt = A x + B u, y = C x + D u with x = [dq, qvel, act] (2 nv + na), u all nu actuators,
            y all sensor values; A, B in 1/s.
        """
        m, d = self.model, self.data
        nv, na, nu = m.nv, m.na, m.nu
        nx = 2 * nv + na
        qpos0, qvel0 = d.qpos.copy(), d.qvel.copy()
        act0, ctrl0 = d.act.copy(), d.ctrl.copy()
        early = m.actuator_actearly.copy()
        m.actuator_actearly[:] = 0

        def evaluate(dx: np.ndarray, du: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            d.qpos[:] = qpos0
            mujoco.mj_integratePos(m, d.qpos, dx[:nv], 1.0)  # tangent-space position step
            d.qvel[:] = qvel0 + dx[nv : 2 * nv]
            d.act[:] = act0 + dx[2 * nv :]
            d.ctrl[:] = ctrl0 + du
            mujoco.mj_forward(m, d)
            return np.concatenate([d.qvel, d.qacc, d.act_dot]), d.sensordata.copy()

        def column(dx: np.ndarray, du: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            fp, yp = evaluate(eps * dx, eps * du)
            fm, ym = evaluate(-eps * dx, -eps * du)
            return (fp - fm) / (2 * eps), (yp - ym) / (2 * eps)

        try:
            cols = [column(np.eye(nx)[j], np.zeros(nu)) for j in range(nx)]
            A = np.column_stack([c[0] for c in cols])
            C = np.column_stack([c[1] for c in cols])
            cols = [column(np.zeros(nx), np.eye(nu)[j]) for j in range(nu)]
            B = np.column_stack([c[0] for c in cols]) if nu else np.zeros((nx, 0))
            D = np.column_stack([c[1] for c in cols]) if nu else np.zeros((m.nsensordata, 0))
        finally:
            m.actuator_actearly[:] = early
            d.qpos[:], d.qvel[:], d.act[:], d.ctrl[:] = qpos0, qvel0, act0, ctrl0
            mujoco.mj_forward(m, d)
        return A, B, C, D

    def actuator_ids(self, names) -> list[int]:
        return [self._actuator(n, "actuators") for n in names]

    def sensor_indices(self, specs) -> list[int]:
        return [self._sensor(s, "sensors") for s in specs]
