<!--
  mslms reference configuration: helicopter-style main gearbox on four active piezo struts plus an
  anti-torque membrane, on a compliant airframe deck (docs/models.md).

  Layout (world frame, z up, m): deck centre of mass at the origin, deck top at z = 0.05; gearbox centre
  of mass at z = 0.60 (0.6 m housing cube); strut feet on the deck at (+-0.55, +-0.55, 0.05), strut tops on
  the gearbox at (+-0.3, +-0.3, +0.1) local; strut i = foot i -> top i, numbered counter-clockwise from the
  +x+y corner; 0.740 m long, 28.5 deg from vertical, the four lines meet on the mast axis at the rotor
  hub (gearbox z = +0.88, focal-point pylon). Anti-torque membrane: four horizontal tangential links
  (pinwheel) in the plane gearbox z = -0.28, from the gearbox to posts on the deck.

  Inputs u (nu = 6):  piezo0..piezo3 (V, ctrl > 0 lengthens the strut, clamped to +-100 V, 5 kHz
    amplifier) | mesh_force (N along the mesh line of action, with its torque ripple) at site "mesh" |
    rotor_thrust (N, vibratory part; a steady 40 kN is always applied).
  Sensors (3 values each, site frames, site z along the strut from foot to gearbox):
    foot0_acc..foot3_acc (error sensors, deck side), top0_acc..top3_acc (gearbox side), m/s^2, include g;
    foot0_force..foot3_force (load cells, N, z > 0 = compression, z < 0 = tension).
  Linearisation state x = [dq (12: deck 6, gearbox 6), qvel (12), act (4 amplifier voltages)].

  Settled state (gravity + 40 kN thrust, after 0.5 s): every strut in tension 10.8 kN; gearbox up 79 um,
  deck up 18 um.

  Modes of the settled linearisation (mjd_transitionFD, s = log(z) / dt; f = |s| / 2 pi,
  zeta = -Re s / |s|; "gb KE" = share of the modal kinetic energy in the gearbox; pairs are x/y-symmetric):
      f (Hz)  zeta (%)  gb KE   shape
      179.5   1.45      86 %    gearbox lateral sway on struts + membrane, deck rocking in phase (pair)
      224.5   1.84      80 %    gearbox vertical bounce on the struts, deck in phase
      326.4   2.50      92 %    gearbox yaw on the membrane
      345.7   2.75      38 %    deck roll/pitch + lateral with gearbox rocking (pair)
      432.9   3.56      20 %    deck vertical, gearbox in anti-phase
      457.9   3.53      49 %    deck lateral with gearbox rocking (pair)
      463.6   3.16       8 %    deck yaw, gearbox in anti-phase
      514.0   4.10      27 %    deck roll/pitch with gearbox rocking (pair)
      real    s = -31416 1/s    4 piezo amplifier poles (5.0 kHz)
  max |z| = 0.99918 (strictly stable). Continuous-time values (dt -> 0) are 0.1-0.2 % higher in f.
  The mesh band 500-2000 Hz therefore starts at the top suspension modes and lies above the rest.
  Without the membrane the linearisation has undamped 3.4 Hz rocking (pendulum about the focal point)
  and 6.7 Hz yaw (strut-tension geometric stiffness) modes, |z| = 1: the mechanism the membrane removes.
-->
<mujoco model="gearbox_struts">
  <compiler angle="radian" autolimits="true"/>

  <!-- timestep 5e-5 s = 20 kHz physics rate (docs/models.md); implicitfast: tendon/joint damping and
       actuator velocity terms implicit, stable for the stiff damped struts (highest mode ~0.5 kHz,
       omega dt ~ 0.16 << 2); gravity 9.81 m/s^2 (standard), on -->
  <option timestep="5e-5" integrator="implicitfast" gravity="0 0 -9.81">
    <!-- nothing is meant to touch: skip collision detection; and the model has no constraint of any kind
         (no contacts, equalities, joint or tendon limits, friction loss: nefc = 0 on every step), so the
         constraint pipeline is skipped too: the same trajectory to the bit, 0.3 us less per mj_step
         (docs/models.md, "Cost") -->
    <flag contact="disable" constraint="disable"/>
  </option>

  <default>
    <!-- visual-only geometry: no collisions; every mass comes from an explicit <inertial> element -->
    <geom contype="0" conaffinity="0" group="1"/>
    <site size="0.015" group="2"/>
    <default class="strut">
      <!-- strut axial stiffness 2.0e8 N/m: inside the 14-273 MN/m anchor range of main-gearbox struts
           (docs/models.md), upper part so that the suspension modes reach the bottom of the 500-2000 Hz
           mesh band (200 kg on 4 struts cannot go much higher inside the anchor range);
           damping 5000 N s/m = beta k with beta = 2.5e-5 s (stiffness-proportional):
           zeta = beta omega / 2 = 1.6 % at 200 Hz, 3.9 % at 500 Hz: a few % over the suspension modes;
           springlength -1: rest length = length at qpos0 (the settled state then carries the preload);
           width 0.02 m: rendering only -->
      <tendon stiffness="2e8" damping="5000" springlength="-1" width="0.02" rgba="0.85 0.6 0.2 1"/>
      <!-- piezo stack per strut, force = gainprm * act (N), act = amplifier output (V):
           gainprm 50 N/V: blocked force per volt of a multilayer stack of ~10-25 mm cross-section
             (commercial stacks: tens of N/V); 5 kN blocked force at 100 V, 25 um free stroke against
             the 200 MN/m strut;
           ctrlrange -100..100 V: AC drive swing about the stack's DC bias point (bias elongation is
             part of the settled state); ctrllimited: saturation is real, ctrl clamped before dynamics;
           filterexact, dynprm 3.1831e-5 s = 1/(2 pi 5 kHz): amplifier bandwidth 5 kHz (current-limited
             amplifier into a uF-class stack), above the 2 kHz top of the mesh band (22 deg lag there),
             below the 10 kHz Nyquist rate; exact exponential update (filter = Euler: unstable dt > 2 tau);
           actearly true: force uses the voltage at the end of the step (no hidden extra sample delay) -->
      <general gainprm="50" ctrllimited="true" ctrlrange="-100 100" dyntype="filterexact"
               dynprm="3.1831e-5" actearly="true"/>
    </default>
    <default class="membrane">
      <!-- anti-torque membrane link: in-plane stiffness 2e8 N/m per link (assumed: same as a strut,
           within the 14-273 MN/m anchor range; the plate is stiff in its plane and has no out-of-plane
           stiffness); damping 5000 N s/m = beta k, beta = 2.5e-5 s as for the struts -->
      <tendon stiffness="2e8" damping="5000" springlength="-1" width="0.012" rgba="0.3 0.7 0.3 1"/>
    </default>
    <default class="foot">
      <!-- strut foot fitting + load cell: 1 kg (assumed rod-end/clevis/load-cell mass, "light"),
           inertia of a ~0.06 m block: m a^2 / 6 = 6e-4 kg m^2 -->
      <geom type="cylinder" size="0.03 0.02" rgba="0.6 0.6 0.6 1"/>
    </default>
  </default>

  <worldbody>
    <light name="main_light" pos="0 0 3" dir="0 0 -1"/>

    <!-- ============ airframe deck: rigid roof section on 6 equivalent mount springs ============
         The deck stands for the receiving airframe structure (main-rotor deck / roof beams); its mount
         springs give it its own modes, so that strut-foot accelerations are meaningful. The deck centre
         of mass is the world origin; deck top surface at z = 0.05 m. -->
    <body name="deck" pos="0 0 0">
      <!-- mass 400 kg: roof-deck section around the gearbox, twice the gearbox (assumed; a receiving
           structure heavier than the source); inertia of a 1.6 x 1.6 x 0.1 m plate:
           Ixx = Iyy = m (1.6^2 + 0.1^2) / 12 = 86 kg m^2, Izz = m (1.6^2 + 1.6^2) / 12 = 171 kg m^2 -->
      <inertial pos="0 0 0" mass="400" diaginertia="86 86 171"/>
      <!-- equivalent airframe flexibility at the deck centre. stiffness k = I (2 pi f)^2 with deck-alone
           target frequencies f (design choice: deck modes a few hundred Hz, below/among the gear-mesh
           band); damping c = 2 zeta sqrt(k I), zeta = 0.03 (built-up riveted structure, a few %). -->
      <!-- x, y: f = 400 Hz: k = 400 (2 pi 400)^2 = 2.527e9 N/m, c = 6.03e4 N s/m -->
      <joint name="deck_x" type="slide" axis="1 0 0" stiffness="2.527e9" damping="6.03e4"/>
      <joint name="deck_y" type="slide" axis="0 1 0" stiffness="2.527e9" damping="6.03e4"/>
      <!-- z: f = 350 Hz: k = 400 (2 pi 350)^2 = 1.934e9 N/m, c = 5.28e4 N s/m -->
      <joint name="deck_z" type="slide" axis="0 0 1" stiffness="1.934e9" damping="5.28e4"/>
      <!-- roll, pitch: f = 350 Hz: k = 86 (2 pi 350)^2 = 4.159e8 N m/rad, c = 1.135e4 N m s/rad -->
      <joint name="deck_rx" type="hinge" axis="1 0 0" stiffness="4.159e8" damping="1.135e4"/>
      <joint name="deck_ry" type="hinge" axis="0 1 0" stiffness="4.159e8" damping="1.135e4"/>
      <!-- yaw: f = 450 Hz: k = 171 (2 pi 450)^2 = 1.367e9 N m/rad, c = 2.90e4 N m s/rad -->
      <joint name="deck_rz" type="hinge" axis="0 0 1" stiffness="1.367e9" damping="2.90e4"/>
      <!-- deck plate 1.6 x 1.6 x 0.1 m (visual) -->
      <geom name="deck_geom" type="box" size="0.8 0.8 0.05" rgba="0.55 0.6 0.65 1"/>

      <!-- anti-torque membrane anchors on the deck: posts up to the membrane plane z = 0.32 m.
           Each link is horizontal and tangential (pinwheel), 0.30 m long, at radius 0.25 m on the
           gearbox: links 1/3 resist x, links 0/2 resist y, all four resist yaw. -->
      <geom name="membrane_post0" type="cylinder" fromto="0.25 0.30 0.05 0.25 0.30 0.32" size="0.015"
            rgba="0.3 0.5 0.3 1"/>
      <geom name="membrane_post1" type="cylinder" fromto="-0.30 0.25 0.05 -0.30 0.25 0.32" size="0.015"
            rgba="0.3 0.5 0.3 1"/>
      <geom name="membrane_post2" type="cylinder" fromto="-0.25 -0.30 0.05 -0.25 -0.30 0.32" size="0.015"
            rgba="0.3 0.5 0.3 1"/>
      <geom name="membrane_post3" type="cylinder" fromto="0.30 -0.25 0.05 0.30 -0.25 0.32" size="0.015"
            rgba="0.3 0.5 0.3 1"/>
      <site name="membrane0_deck" pos="0.25 0.30 0.32"/>
      <site name="membrane1_deck" pos="-0.30 0.25 0.32"/>
      <site name="membrane2_deck" pos="-0.25 -0.30 0.32"/>
      <site name="membrane3_deck" pos="0.30 -0.25 0.32"/>

      <!-- strut feet: light jointless children of the deck on its top surface at (+-0.55, +-0.55) m,
           numbered counter-clockwise from the +x+y corner. Their <force> sensors are the strut load
           cells. Site frames: z along the strut, pointing from the foot to the gearbox end. -->
      <body name="foot0" pos="0.55 0.55 0.05">
        <inertial pos="0 0 0" mass="1" diaginertia="6e-4 6e-4 6e-4"/>
        <geom name="foot0_geom" class="foot"/>
        <site name="foot0" pos="0 0 0" zaxis="-0.25 -0.25 0.65"/>
      </body>
      <body name="foot1" pos="-0.55 0.55 0.05">
        <inertial pos="0 0 0" mass="1" diaginertia="6e-4 6e-4 6e-4"/>
        <geom name="foot1_geom" class="foot"/>
        <site name="foot1" pos="0 0 0" zaxis="0.25 -0.25 0.65"/>
      </body>
      <body name="foot2" pos="-0.55 -0.55 0.05">
        <inertial pos="0 0 0" mass="1" diaginertia="6e-4 6e-4 6e-4"/>
        <geom name="foot2_geom" class="foot"/>
        <site name="foot2" pos="0 0 0" zaxis="0.25 0.25 0.65"/>
      </body>
      <body name="foot3" pos="0.55 -0.55 0.05">
        <inertial pos="0 0 0" mass="1" diaginertia="6e-4 6e-4 6e-4"/>
        <geom name="foot3_geom" class="foot"/>
        <site name="foot3" pos="0 0 0" zaxis="-0.25 0.25 0.65"/>
      </body>
    </body>

    <!-- ============ main gearbox: one rigid free body ============
         centre of mass 0.60 m above the deck origin (0.55 m above the deck top); housing 0.6 m cube. -->
    <body name="gearbox" pos="0 0 0.6">
      <freejoint name="gearbox_free"/>
      <!-- mass 200 kg: a medium helicopter main gearbox is 100-300 kg (docs/models.md);
           inertia: a solid 0.6 m cube gives m a^2 / 6 = 12 kg m^2; roll/pitch raised to 14 kg m^2 for the
           heavier upper housing (planetary stage, mast bearing), yaw lowered to 11 kg m^2 (assumed) -->
      <inertial pos="0 0 0" mass="200" diaginertia="14 14 11"/>
      <geom name="gearbox_housing" type="box" size="0.3 0.3 0.3" rgba="0.35 0.45 0.7 1"/>
      <!-- rotor mast (visual): up to the hub at z = +0.88 m, the struts' focal point -->
      <geom name="gearbox_mast" type="cylinder" fromto="0 0 0.3 0 0 0.88" size="0.06" rgba="0.4 0.4 0.45 1"/>

      <!-- strut attachment lugs on the upper housing at (+-0.3, +-0.3, +0.1) m. The four strut lines
           meet on the mast axis at z = +0.88 m above the gearbox centre (focal-point pylon): the struts
           alone carry the three forces at the focal point, the membrane carries the rest. -->
      <site name="top0" pos="0.3 0.3 0.1" zaxis="-0.25 -0.25 0.65"/>
      <site name="top1" pos="-0.3 0.3 0.1" zaxis="0.25 -0.25 0.65"/>
      <site name="top2" pos="-0.3 -0.3 0.1" zaxis="0.25 0.25 0.65"/>
      <site name="top3" pos="0.3 -0.3 0.1" zaxis="-0.25 0.25 0.65"/>

      <!-- anti-torque membrane attachment points in the membrane plane (gearbox z = -0.28 m, 2 cm above
           the housing bottom), radius 0.25 m -->
      <site name="membrane0_gb" pos="0.25 0 -0.28"/>
      <site name="membrane1_gb" pos="0 0.25 -0.28"/>
      <site name="membrane2_gb" pos="-0.25 0 -0.28"/>
      <site name="membrane3_gb" pos="0 -0.25 -0.28"/>

      <!-- gear-mesh excitation point: input spiral-bevel mesh, off-centre (0.20, 0, -0.10) m (assumed
           layout) so that mesh forces also excite rotations; frame = gearbox axes -->
      <site name="mesh" pos="0.2 0 -0.1"/>
      <!-- rotor hub on the mast at the focal point (0, 0, 0.88) m: steady rotor thrust acts here -->
      <site name="hub" pos="0 0 0.88"/>
    </body>
  </worldbody>

  <tendon>
    <!-- four active struts, foot (deck side) to top (gearbox side), 0.740 m long, 28.5 deg from vertical -->
    <spatial name="strut0" class="strut"><site site="foot0"/><site site="top0"/></spatial>
    <spatial name="strut1" class="strut"><site site="foot1"/><site site="top1"/></spatial>
    <spatial name="strut2" class="strut"><site site="foot2"/><site site="top2"/></spatial>
    <spatial name="strut3" class="strut"><site site="foot3"/><site site="top3"/></spatial>
    <!-- anti-torque membrane: four horizontal tangential links, 0.30 m long -->
    <spatial name="membrane0" class="membrane"><site site="membrane0_deck"/><site site="membrane0_gb"/></spatial>
    <spatial name="membrane1" class="membrane"><site site="membrane1_deck"/><site site="membrane1_gb"/></spatial>
    <spatial name="membrane2" class="membrane"><site site="membrane2_deck"/><site site="membrane2_gb"/></spatial>
    <spatial name="membrane3" class="membrane"><site site="membrane3_deck"/><site site="membrane3_gb"/></spatial>
  </tendon>

  <actuator>
    <!-- u[0:4]: piezo stacks (V); ctrl > 0 lengthens the strut -->
    <general name="piezo0" class="strut" tendon="strut0"/>
    <general name="piezo1" class="strut" tendon="strut1"/>
    <general name="piezo2" class="strut" tendon="strut2"/>
    <general name="piezo3" class="strut" tendon="strut3"/>
    <!-- u[4]: gear-mesh excitation at site "mesh", gearbox axes: ctrl = the mesh force (N) along the line of
         action (0.34, 0.20, 0.92) (unit to 0.3 %: a spiral-bevel mesh, mostly axial/vertical) plus the torque
         ripple it makes about the output shaft, 0.12 N m per N (the 0.12 m pitch radius). One actuator for
         force and moment: one scalar input per step, and each site actuator costs ~0.15 us per mj_step.
         Unlimited (not a saturating device). -->
    <motor name="mesh_force" site="mesh" gear="0.34 0.2 0.92 0 0 0.12" ctrllimited="false"/>
    <!-- u[5]: rotor thrust at the hub along the mast (N) = 4.0e4 + ctrl. biasprm 4.0e4 N: steady hover
         thrust of a ~4 t aircraft (4000 kg x 9.81 m/s^2, consistent with a 200 kg gearbox) -> settled strut
         tension ~10 kN each, within the kN to tens of kN of main-gearbox struts (docs/models.md); ctrl = vibratory hub thrust
         (N/rev loads), limited to +-1e4 N (assumed, 25 % of steady) -->
    <general name="rotor_thrust" site="hub" gear="0 0 1 0 0 0" gainprm="1" biastype="affine" biasprm="4.0e4 0 0"
             ctrllimited="true" ctrlrange="-1e4 1e4"/>
  </actuator>

  <sensor>
    <!-- error sensors: accelerometers at the strut feet, airframe side (m/s^2, site frame: z along the
         strut; proper acceleration, so the static part includes g) -->
    <accelerometer name="foot0_acc" site="foot0"/>
    <accelerometer name="foot1_acc" site="foot1"/>
    <accelerometer name="foot2_acc" site="foot2"/>
    <accelerometer name="foot3_acc" site="foot3"/>
    <!-- reference/diagnostic accelerometers at the gearbox end of each strut (m/s^2, site frame) -->
    <accelerometer name="top0_acc" site="top0"/>
    <accelerometer name="top1_acc" site="top1"/>
    <accelerometer name="top2_acc" site="top2"/>
    <accelerometer name="top3_acc" site="top3"/>
    <!-- strut load cells: force from the deck on the foot (N, site frame; z > 0 = strut compression,
         z < 0 = tension); includes the 1 kg foot's weight and inertia -->
    <force name="foot0_force" site="foot0"/>
    <force name="foot1_force" site="foot1"/>
    <force name="foot2_force" site="foot2"/>
    <force name="foot3_force" site="foot3"/>
  </sensor>
</mujoco>
