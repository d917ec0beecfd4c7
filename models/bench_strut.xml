<!--
  mslms lab bench: one active piezo strut between a guided mass and a rigid base.

  Purpose: fast tests and the closed-form check of passive force transmissibility
      |F_base / F_exc| = sqrt((1 + (2 zeta r)^2) / ((1 - r^2)^2 + (2 zeta r)^2)),   r = f / fn,
  with m = 50 kg (body "mass"), k = 2e7 N/m and c = 3162.28 N s/m (tendon "strut"):
      fn   = sqrt(k/m) / (2 pi)  = 100.66 Hz
      zeta = c / (2 sqrt(k m))   = 0.0500
  Static sag under gravity m g / k = 24.5 um (settle before measuring; the strut is then in
  compression by m g = 490.5 N, the load cell additionally carries the base's own 1 kg).

  Layout (z up, world frame, m):
      base "bench_base" (jointless, welded to the world; its force sensor is the load cell)
        site "foot" at z = 0.01 (strut end, base side)
      mass "mass" on slide joint "mass_z" along z, centre at z = 0.20
        site "top"  at z = 0.10 (strut end, mass side), strut length 0.09 m at qpos0
        site "mesh" at the mass centre (excitation input point)

  Sign conventions (MuJoCo 4.0.1, checked):
      - "piezo" ctrl > 0 lengthens the strut (pushes base and mass apart).
      - "foot_force" z > 0 is compression of the strut (the world pushes the base up).
      - accelerometers read proper acceleration: +9.81 m/s^2 along world z at rest; use the dynamic part.
  Actuator order: u = [piezo (V), mesh_force (N)]. Sensor order: foot_force(3), foot_acc(3), mass_acc(3).
-->
<mujoco model="bench_strut">
  <compiler angle="radian" autolimits="true"/>

  <!-- timestep 5e-5 s = 20 kHz physics rate (docs/models.md: a sound default for stiff damped tendons).
       implicitfast: tendon damping and actuator velocity terms integrated implicitly (stable at this dt).
       gravity 9.81 m/s^2 (standard), on: the strut carries a settled preload. -->
  <option timestep="5e-5" integrator="implicitfast" gravity="0 0 -9.81">
    <!-- no contacts in this model (nothing touches): skip collision detection; and no constraint of any
         kind (nefc = 0 on every step): skip the constraint pipeline too, the same trajectory to the bit
         (docs/models.md, "Cost") -->
    <flag contact="disable" constraint="disable"/>
  </option>

  <default>
    <!-- visual-only geometry: no collisions; masses come from the explicit <inertial> elements -->
    <geom contype="0" conaffinity="0" group="1"/>
  </default>

  <worldbody>
    <light name="bench_light" pos="0 0 2" dir="0 0 -1"/>

    <!-- rigid bench base, welded to the world. Jointless, so its <force> sensor reads the force the
         world exerts on it: strut load plus its own weight. -->
    <body name="bench_base" pos="0 0 0">
      <!-- mass 1 kg: load-cell plate (assumed, only adds a constant 9.81 N to the load-cell reading);
           inertia 1e-3 kg m^2: small plate, irrelevant (body does not move) -->
      <inertial pos="0 0 0" mass="1" diaginertia="1e-3 1e-3 1e-3"/>
      <!-- plate 0.2 x 0.2 x 0.02 m (visual) -->
      <geom name="bench_base_geom" type="box" size="0.1 0.1 0.01" rgba="0.5 0.5 0.5 1"/>
      <!-- strut end on the base, z axis along the strut (up, toward the mass) -->
      <site name="foot" pos="0 0 0.01" size="0.01"/>
    </body>

    <!-- guided mass (the "gearbox" of the bench), one DOF along the strut axis -->
    <body name="mass" pos="0 0 0.2">
      <!-- slide along world z = strut axis; no joint stiffness/damping: all of it is in the strut -->
      <joint name="mass_z" type="slide" axis="0 0 1"/>
      <!-- mass 50 kg: brief's typical bench mass (gives fn ~ 100 Hz with k = 2e7 N/m);
           inertia irrelevant for a slide joint, set for a 0.2 m cube: m a^2 / 6 = 0.333 kg m^2 -->
      <inertial pos="0 0 0" mass="50" diaginertia="0.333 0.333 0.333"/>
      <!-- 0.2 m cube (visual) -->
      <geom name="mass_geom" type="box" size="0.1 0.1 0.1" rgba="0.3 0.4 0.7 1"/>
      <!-- strut end on the mass (bottom face), z axis along the strut -->
      <site name="top" pos="0 0 -0.1" size="0.01"/>
      <!-- excitation point at the mass centre; site z = strut axis, so mesh_force acts along the strut -->
      <site name="mesh" pos="0 0 0" size="0.01"/>
    </body>
  </worldbody>

  <tendon>
    <!-- the active strut: axial spring-damper between base and mass.
         stiffness 2e7 N/m: brief's bench value (fn = 100.66 Hz with 50 kg);
         damping 3162.28 N s/m = 2 zeta sqrt(k m) with zeta = 0.05 (brief's typical strut damping);
         springlength -1: rest length = length at qpos0 (0.09 m), gravity then sags it by 24.5 um;
         width 0.01 m: rendering only -->
    <spatial name="strut" stiffness="2e7" damping="3162.28" springlength="-1" width="0.01"
             rgba="0.8 0.6 0.2 1">
      <site site="foot"/>
      <site site="top"/>
    </spatial>
  </tendon>

  <actuator>
    <!-- piezo stack in the strut: force = gainprm * act (N), act = amplifier output voltage (V).
         gainprm 50 N/V: blocked force per volt of a multilayer stack of ~10-25 mm cross-section
           (order of magnitude of commercial stacks: tens of N/V), i.e. 5 kN blocked force at 100 V,
           free stroke F/k: 25 um in a 200 MN/m gearbox strut; 250 um in this soft bench strut, more
           than a real stack delivers (the bench serves checks, not stroke realism);
         ctrlrange -100..100 V: AC drive swing about the stack's DC bias point (the bias elongation is
           part of the settled state); ctrllimited: saturation is real, ctrl is clamped before dynamics;
         dyntype filterexact, dynprm 3.1831e-5 s = 1/(2 pi 5 kHz): first-order amplifier bandwidth of
           5 kHz, typical of a current-limited piezo amplifier into a uF-class stack; above the 2 kHz top
           of the mesh band (22 deg lag at 2 kHz), below the 10 kHz Nyquist rate of the 20 kHz physics;
           filterexact integrates exp(-dt/tau) exactly (filter = Euler, unstable for dt > 2 tau);
         actearly true: the force uses the voltage at the end of the step, no extra sample of delay
           (the loop's computation delay is modelled explicitly by the simulator) -->
    <general name="piezo" tendon="strut" gainprm="50" ctrllimited="true" ctrlrange="-100 100"
             dyntype="filterexact" dynprm="3.1831e-5" actearly="true"/>
    <!-- excitation input channel: force (N) on the mass along site z (= strut axis);
         gear 1: ctrl is the force in N; unlimited (the excitation is not a saturating device) -->
    <motor name="mesh_force" site="mesh" gear="0 0 1 0 0 0" ctrllimited="false"/>
  </actuator>

  <sensor>
    <!-- load cell at the base (N, site frame; z > 0 = strut compression) -->
    <force name="foot_force" site="foot"/>
    <!-- accelerometer at the base (m/s^2): the base is rigid, so only +g; kept for interface parity -->
    <accelerometer name="foot_acc" site="foot"/>
    <!-- accelerometer on the mass at the strut end (m/s^2, includes +g) -->
    <accelerometer name="mass_acc" site="top"/>
  </sensor>
</mujoco>
