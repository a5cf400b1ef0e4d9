<!--
  GMTA-E1 electric van: the vehicle only (no floor, no rollers, no lights). The scenes in scenes/ include
  this file; it also opens on its own in `python -m mujoco.viewer`.

  Frames and signs: x points forward (driving direction), y to the left, z up. The chassis frame sits
  at the centre of the rear axle; every spin joint is defined so that a positive speed means the van
  drives forward (wheels and the diff carrier turn about +y, motor rotor and gearbox output about +x).

  Degrees of freedom:
    chassis_x       slide along x: the translating mass (the dyno scene straps it, the road scene lets it run)
    motor_rotor     rotor + gearbox input shaft
    gearbox_output  gearbox output shaft + propshaft
    diff_carrier    differential carrier (crown wheel)
    wheel_*_spin    the four wheels; the rear half-shafts are rigid with their wheels

  Couplings (equality constraints, stiff global default below):
    gear_1..gear_5  motor_rotor = ratio_k * gearbox_output (only the engaged gear is active)
    final_drive     gearbox_output = final_ratio * diff_carrier
    diff_balance    open differential: carrier = (left + right) / 2, via the fixed tendon `diff`

  Every number below is a plausible placeholder: twin.sim.build_model overwrites the ones that have
  their home in models/van/params.yaml (masses, inertias, ratios, solref, ctrlrange, wheel radius in the
  couplings). The visual geometry (body, wheels) is drawn at the placeholder tyre radius 0.29 m.
-->
<mujoco model="gmta_e1_van">
  <compiler angle="radian" autolimits="true"/>

  <default>
    <!-- Stiff couplings (mujoco.md 2.2): solref[0] = 2 x timestep (the refsafe minimum), set from Python;
         impedance 0.9999 (MuJoCo's maximum): with 0.99/0.999 the motor/wheel ratio error 20 ms after a
         torque step from rest was 1.8e-4 at 2 ms steps, with 0.9999 it is 1.7e-6 (2.4e-5 at 5 ms steps). -->
    <equality solref="0.004 1" solimp="0.9999 0.9999 0.001 0.5 2"/>
    <default class="van">
      <joint type="hinge" limited="false" damping="0" frictionloss="0"/>
      <default class="wheel">
        <joint axis="0 1 0"/>
      </default>
      <default class="driveline">
        <joint axis="1 0 0"/>
      </default>
      <default class="visual">
        <geom type="box" contype="0" conaffinity="0" group="2" material="van_paint"/>
        <default class="accent">
          <geom material="van_accent"/>
        </default>
        <default class="glass">
          <geom material="van_glass"/>
        </default>
        <default class="trim">
          <geom material="van_trim"/>
        </default>
        <default class="headlight">
          <geom material="van_headlight"/>
        </default>
        <default class="taillight">
          <geom material="van_taillight"/>
        </default>
        <default class="indicator">
          <geom material="van_indicator"/>
        </default>
        <default class="steel">
          <geom type="cylinder" material="van_steel"/>
        </default>
        <default class="tyre">
          <geom type="cylinder" size="0.29" material="van_tyre"/>
        </default>
        <default class="rim">
          <geom type="cylinder" size="0.19" material="van_rim"/>
        </default>
        <default class="hub">
          <geom type="cylinder" size="0.055" material="van_trim"/>
        </default>
        <default class="spoke">
          <geom size="0.085 0.004 0.02" material="van_spoke"/>
        </default>
        <default class="wheel_mark">
          <geom size="0.025 0.004 0.03" material="van_mark"/>
        </default>
        <default class="shaft_mark">
          <geom material="van_mark"/>
        </default>
      </default>
    </default>
  </default>

  <asset>
    <material name="van_paint" rgba="0.93 0.94 0.95 1" specular="0.5" shininess="0.6" reflectance="0.05"/>
    <material name="van_accent" rgba="0.05 0.36 0.72 1" specular="0.5" shininess="0.6"/>
    <material name="van_glass" rgba="0.06 0.08 0.11 1" specular="1" shininess="0.95" reflectance="0.25"/>
    <material name="van_trim" rgba="0.13 0.13 0.14 1" specular="0.2" shininess="0.2"/>
    <material name="van_headlight" rgba="1 0.98 0.85 1" emission="0.8" specular="1"/>
    <material name="van_taillight" rgba="0.85 0.05 0.05 1" emission="0.5"/>
    <material name="van_indicator" rgba="1 0.55 0.05 1" emission="0.4"/>
    <material name="van_plate" rgba="0.98 0.98 0.96 1" specular="0.1"/>
    <material name="van_steel" rgba="0.45 0.46 0.48 1" specular="0.6" shininess="0.5"/>
    <material name="van_tyre" rgba="0.06 0.06 0.06 1" specular="0.05" shininess="0.1"/>
    <material name="van_rim" rgba="0.78 0.79 0.81 1" specular="0.9" shininess="0.8"/>
    <material name="van_spoke" rgba="0.18 0.18 0.2 1" specular="0.3"/>
    <material name="van_mark" rgba="1 0.78 0 1" emission="0.25"/>
  </asset>

  <worldbody>
    <!-- Chassis frame at the rear-axle centre, 0.29 m (tyre radius) above the ground. -->
    <body name="chassis" pos="0 0 0.29" childclass="van">
      <joint name="chassis_x" type="slide" axis="1 0 0"/>
      <!-- mass = vehicle.mass_kg minus the seven spinning bodies (set from Python) -->
      <inertial pos="1.3 0 0.55" mass="1369.993" diaginertia="650 2300 2400"/>
      <!-- cameras that travel with the van (on the road; on the dyno the chassis stands still) -->
      <camera name="side" pos="1.3 -7.0 1.61" xyaxes="1 0 0 0 0.2028 0.9792" mode="trackcom"/>
      <camera name="rear_quarter" pos="-4.6 -4.4 2.01" xyaxes="0.6178 -0.7863 0 0.1826 0.1434 0.9727"
              mode="trackcom"/>
      <camera name="chase" pos="-8 0 2.11" xyaxes="0 -1 0 0.2002 0 0.9798" mode="trackcom"/>

      <!-- body: box-van cargo body, cab with sloped windscreen, hood -->
      <geom name="body_cargo" class="visual" pos="0.6 0 0.915" size="1.45 0.82 0.735"/>
      <geom name="body_cab" class="visual" pos="2.4 0 1.135" size="0.35 0.8 0.415"/>
      <geom name="body_hood" class="visual" pos="2.75 0 0.45" size="0.7 0.82 0.27"/>
      <geom name="body_a_pillar" class="visual" pos="2.772 0 1.019" size="0.2 0.8 0.438" euler="0 -0.473 0"/>
      <geom name="windscreen" class="glass" pos="2.953 0 1.113" size="0.006 0.74 0.39" euler="0 -0.473 0"/>
      <geom name="window_left" class="glass" pos="2.42 0.803 1.1" size="0.27 0.006 0.27"/>
      <geom name="window_right" class="glass" pos="2.42 -0.803 1.1" size="0.27 0.006 0.27"/>
      <geom name="roof_cab_visor" class="accent" pos="2.6 0 1.56" size="0.12 0.78 0.02"/>
      <!-- livery stripe, door seams, mirrors -->
      <geom class="accent" pos="0.6 0.823 0.64" size="1.43 0.004 0.07"/>
      <geom class="accent" pos="0.6 -0.823 0.64" size="1.43 0.004 0.07"/>
      <geom class="accent" pos="2.75 0.823 0.64" size="0.68 0.004 0.07"/>
      <geom class="accent" pos="2.75 -0.823 0.64" size="0.68 0.004 0.07"/>
      <geom class="trim" pos="2.04 0.824 0.9" size="0.006 0.003 0.7"/>
      <geom class="trim" pos="2.04 -0.824 0.9" size="0.006 0.003 0.7"/>
      <geom class="trim" pos="-0.853 0 0.95" size="0.003 0.006 0.68"/>
      <geom name="mirror_left" class="trim" pos="2.82 0.9 1.02" size="0.04 0.08 0.09"/>
      <geom name="mirror_right" class="trim" pos="2.82 -0.9 1.02" size="0.04 0.08 0.09"/>
      <!-- bumpers, grille, number plates -->
      <geom name="bumper_front" class="trim" pos="3.5 0 0.2" size="0.05 0.8 0.1"/>
      <geom name="bumper_rear" class="trim" pos="-0.9 0 0.2" size="0.05 0.8 0.1"/>
      <geom name="grille" class="trim" pos="3.453 0 0.5" size="0.003 0.42 0.12"/>
      <geom name="plate_front" class="visual" material="van_plate" pos="3.552 0 0.2" size="0.003 0.25 0.055"/>
      <geom name="plate_rear" class="visual" material="van_plate" pos="-0.952 0 0.2" size="0.003 0.25 0.055"/>
      <!-- lights -->
      <geom name="headlight_left" class="headlight" pos="3.455 0.6 0.55" size="0.004 0.13 0.065"/>
      <geom name="headlight_right" class="headlight" pos="3.455 -0.6 0.55" size="0.004 0.13 0.065"/>
      <geom name="indicator_left" class="indicator" pos="3.455 0.77 0.55" size="0.004 0.035 0.05"/>
      <geom name="indicator_right" class="indicator" pos="3.455 -0.77 0.55" size="0.004 0.035 0.05"/>
      <geom name="taillight_left" class="taillight" pos="-0.855 0.72 0.6" size="0.004 0.07 0.22"/>
      <geom name="taillight_right" class="taillight" pos="-0.855 -0.72 0.6" size="0.004 0.07 0.22"/>
      <!-- fender flares over the wheels -->
      <geom class="trim" pos="0 0.86 0.34" size="0.38 0.05 0.025"/>
      <geom class="trim" pos="0 -0.86 0.34" size="0.38 0.05 0.025"/>
      <geom class="trim" pos="2.6 0.86 0.34" size="0.38 0.05 0.025"/>
      <geom class="trim" pos="2.6 -0.86 0.34" size="0.38 0.05 0.025"/>
      <!-- frame rails and the non-rotating driveline housings -->
      <geom class="trim" pos="1.25 0.45 0.15" size="2.05 0.04 0.03"/>
      <geom class="trim" pos="1.25 -0.45 0.15" size="2.05 0.04 0.03"/>
      <geom name="motor_housing" class="steel" fromto="2.2 0 0 2.75 0 0" size="0.14"/>
      <geom name="gearbox_housing" class="steel" fromto="1.75 0 0 2.2 0 0" size="0.11"/>
      <geom name="diff_housing" class="steel" type="sphere" size="0.15"/>
      <geom class="steel" fromto="0 0.14 0 0 0.6 0" size="0.045"/>
      <geom class="steel" fromto="0 -0.14 0 0 -0.6 0" size="0.045"/>

      <!-- driveline -->
      <body name="motor_rotor" pos="2.75 0 0">
        <joint name="motor_rotor" class="driveline" armature="0.288"/>
        <inertial pos="0 0 0" mass="0.001" diaginertia="1e-6 1e-6 1e-6"/>
        <geom name="motor_pulley" class="steel" fromto="0 0 0 0.05 0 0" size="0.09"/>
        <geom class="shaft_mark" pos="0.054 0 0.06" size="0.004 0.018 0.025"/>
      </body>
      <body name="gearbox_output" pos="1.75 0 0">
        <joint name="gearbox_output" class="driveline" armature="0.001"/>
        <inertial pos="0 0 0" mass="0.001" diaginertia="1e-6 1e-6 1e-6"/>
        <geom name="propshaft" class="steel" fromto="0 0 0 -1.6 0 0" size="0.035"/>
        <geom class="shaft_mark" pos="-0.06 0 0" size="0.025 0.055 0.012"/>
        <geom class="shaft_mark" pos="-1.54 0 0" size="0.025 0.055 0.012"/>
        <geom class="shaft_mark" pos="-0.8 0 0.037" size="0.06 0.02 0.004"/>
      </body>
      <body name="diff_carrier" pos="0 0 0">
        <joint name="diff_carrier" class="driveline" axis="0 1 0" armature="0.002"/>
        <inertial pos="0 0 0" mass="0.001" diaginertia="1e-6 1e-6 1e-6"/>
        <geom name="crown_wheel" class="steel" fromto="0 -0.02 0 0 0.02 0" size="0.12"/>
      </body>

      <!-- wheels: tyre, rim, five contrasting spokes and a yellow mark so that rotation shows -->
      <body name="wheel_rl" pos="0 0.8 0">
        <joint name="wheel_rl_spin" class="wheel" armature="1.152"/>
        <inertial pos="0 0 0" mass="0.001" diaginertia="1e-6 1e-6 1e-6"/>
        <geom name="wheel_rl_tyre" class="tyre" fromto="0 -0.095 0 0 0.095 0"/>
        <geom class="rim" fromto="0 0 0 0 0.098 0"/>
        <geom class="hub" fromto="0 0.098 0 0 0.106 0"/>
        <geom class="spoke" pos="0.0000 0.100 0.1100" euler="0 -1.5708 0"/>
        <geom class="spoke" pos="-0.1046 0.100 0.0340" euler="0 -2.8274 0"/>
        <geom class="spoke" pos="-0.0647 0.100 -0.0890" euler="0 2.1991 0"/>
        <geom class="spoke" pos="0.0647 0.100 -0.0890" euler="0 0.9425 0"/>
        <geom class="spoke" pos="0.1046 0.100 0.0340" euler="0 -0.3142 0"/>
        <geom class="wheel_mark" pos="0 0.096 0.245"/>
        <geom name="half_shaft_left" class="steel" fromto="0 0 0 0 -0.2 0" size="0.03"/>
      </body>
      <body name="wheel_rr" pos="0 -0.8 0">
        <joint name="wheel_rr_spin" class="wheel" armature="1.152"/>
        <inertial pos="0 0 0" mass="0.001" diaginertia="1e-6 1e-6 1e-6"/>
        <geom name="wheel_rr_tyre" class="tyre" fromto="0 0.095 0 0 -0.095 0"/>
        <geom class="rim" fromto="0 0 0 0 -0.098 0"/>
        <geom class="hub" fromto="0 -0.098 0 0 -0.106 0"/>
        <geom class="spoke" pos="0.0000 -0.100 0.1100" euler="0 -1.5708 0"/>
        <geom class="spoke" pos="-0.1046 -0.100 0.0340" euler="0 -2.8274 0"/>
        <geom class="spoke" pos="-0.0647 -0.100 -0.0890" euler="0 2.1991 0"/>
        <geom class="spoke" pos="0.0647 -0.100 -0.0890" euler="0 0.9425 0"/>
        <geom class="spoke" pos="0.1046 -0.100 0.0340" euler="0 -0.3142 0"/>
        <geom class="wheel_mark" pos="0 -0.096 0.245"/>
        <geom name="half_shaft_right" class="steel" fromto="0 0 0 0 0.2 0" size="0.03"/>
      </body>
      <body name="wheel_fl" pos="2.6 0.8 0">
        <joint name="wheel_fl_spin" class="wheel" armature="1.152"/>
        <inertial pos="0 0 0" mass="0.001" diaginertia="1e-6 1e-6 1e-6"/>
        <geom name="wheel_fl_tyre" class="tyre" fromto="0 -0.095 0 0 0.095 0"/>
        <geom class="rim" fromto="0 0 0 0 0.098 0"/>
        <geom class="hub" fromto="0 0.098 0 0 0.106 0"/>
        <geom class="spoke" pos="0.0000 0.100 0.1100" euler="0 -1.5708 0"/>
        <geom class="spoke" pos="-0.1046 0.100 0.0340" euler="0 -2.8274 0"/>
        <geom class="spoke" pos="-0.0647 0.100 -0.0890" euler="0 2.1991 0"/>
        <geom class="spoke" pos="0.0647 0.100 -0.0890" euler="0 0.9425 0"/>
        <geom class="spoke" pos="0.1046 0.100 0.0340" euler="0 -0.3142 0"/>
        <geom class="wheel_mark" pos="0 0.096 0.245"/>
      </body>
      <body name="wheel_fr" pos="2.6 -0.8 0">
        <joint name="wheel_fr_spin" class="wheel" armature="1.152"/>
        <inertial pos="0 0 0" mass="0.001" diaginertia="1e-6 1e-6 1e-6"/>
        <geom name="wheel_fr_tyre" class="tyre" fromto="0 0.095 0 0 -0.095 0"/>
        <geom class="rim" fromto="0 0 0 0 -0.098 0"/>
        <geom class="hub" fromto="0 -0.098 0 0 -0.106 0"/>
        <geom class="spoke" pos="0.0000 -0.100 0.1100" euler="0 -1.5708 0"/>
        <geom class="spoke" pos="-0.1046 -0.100 0.0340" euler="0 -2.8274 0"/>
        <geom class="spoke" pos="-0.0647 -0.100 -0.0890" euler="0 2.1991 0"/>
        <geom class="spoke" pos="0.0647 -0.100 -0.0890" euler="0 0.9425 0"/>
        <geom class="spoke" pos="0.1046 -0.100 0.0340" euler="0 -0.3142 0"/>
        <geom class="wheel_mark" pos="0 -0.096 0.245"/>
      </body>
    </body>
  </worldbody>

  <equality>
    <!-- motor_rotor = ratio * gearbox_output; ratios from driveline.gear_ratios, 1st gear engaged at start -->
    <joint name="gear_1" joint1="motor_rotor" joint2="gearbox_output" polycoef="0 3.636 0 0 0"/>
    <joint name="gear_2" joint1="motor_rotor" joint2="gearbox_output" polycoef="0 1.9641 0 0 0" active="false"/>
    <joint name="gear_3" joint1="motor_rotor" joint2="gearbox_output" polycoef="0 1.428 0 0 0" active="false"/>
    <joint name="gear_4" joint1="motor_rotor" joint2="gearbox_output" polycoef="0 1.0 0 0 0" active="false"/>
    <joint name="gear_5" joint1="motor_rotor" joint2="gearbox_output" polycoef="0 0.801 0 0 0" active="false"/>
    <!-- gearbox_output = final_ratio * diff_carrier -->
    <joint name="final_drive" joint1="gearbox_output" joint2="diff_carrier" polycoef="0 4.3 0 0 0"/>
    <!-- open differential: diff = carrier - (left + right) / 2 held at 0 -->
    <tendon name="diff_balance" tendon1="diff"/>
  </equality>

  <tendon>
    <fixed name="diff">
      <joint joint="diff_carrier" coef="1"/>
      <joint joint="wheel_rl_spin" coef="-0.5"/>
      <joint joint="wheel_rr_spin" coef="-0.5"/>
    </fixed>
  </tendon>

  <actuator>
    <!-- ctrl = motor torque on the rotor [N m]; ctrlrange = +-max(peak, regen peak) torque, set from Python -->
    <motor name="motor_traction" joint="motor_rotor" gear="1" ctrlrange="-137.5 137.5"/>
  </actuator>

  <sensor>
    <jointvel name="chassis_speed" joint="chassis_x"/>
    <jointvel name="motor_rotor_omega" joint="motor_rotor"/>
    <jointvel name="gearbox_output_omega" joint="gearbox_output"/>
    <jointvel name="diff_carrier_omega" joint="diff_carrier"/>
    <jointvel name="wheel_rl_omega" joint="wheel_rl_spin"/>
    <jointvel name="wheel_rr_omega" joint="wheel_rr_spin"/>
    <jointvel name="wheel_fl_omega" joint="wheel_fl_spin"/>
    <jointvel name="wheel_fr_omega" joint="wheel_fr_spin"/>
    <actuatorfrc name="motor_torque" actuator="motor_traction"/>
  </sensor>
</mujoco>
