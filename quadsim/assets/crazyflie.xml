<!--
  Bitcraze Crazyflie 2.0 for quadsim: the one source of truth for the vehicle.

  Sources (cited per value below):
  [F]  MEAM 620 flightsim crazyflie_params.py (UPenn), the parameter set the lab report flew
       with; mass and inertia there come from B. Pfrommer's 2016 Crazyflie 2.0 model
       (5 Vicon markers included). k_thrust "inferred from 14.5 g thrust at 2500 rad/s";
       k_drag "mostly made up" (their words).
  [B]  Bitcraze Crazyflie 2.0 datasheet: 92 x 92 x 29 mm, 92 mm motor-to-motor diagonal,
       45 mm propellers, 7 x 16 mm coreless motors; motor numbering M1 front-right (CCW),
       M2 back-right (CW), M3 back-left (CCW), M4 front-left (CW), seen from above.
  [T]  Motor time constant: 15 ms, the largest lag at which the report's attitude gains
       (K_R/J ~ 4000 1/s^2, omega_n ~ 63 rad/s) still track to sub-centimetre (DESIGN.md
       prototype: fine to 15 ms, degrades at 30 ms, diverges at 50 ms); brushed coreless
       motors of this size settle in a few tens of milliseconds.

  Frames: body x forward, y left, z up (FLU). Rotors in the X layout at
  (+-L/sqrt 2, +-L/sqrt 2, 0) with L = 0.046 m [F][B].
  Actuators: ctrl = commanded rotor thrust in newtons. A first-order filter
  (filterexact, tau [T]) gives the motor lag; the site gear applies the thrust along the
  rotor axis (body z) and the yaw reaction torque -s * gamma * F, with gamma = k_m / k_f
  = 7.8e-11 / 2.3e-8 = 3.3913e-3 m [F] and s = +1 for a CCW rotor (a CCW rotor pushes the
  body CW). Thrust limits: 0 .. k_f * w_max^2 = 2.3e-8 * 2500^2 = 0.14375 N [F].
  Collision: quad geoms contype=1 conaffinity=0; the scene gives world geoms contype=0
  conaffinity=1, so the quad never tests against itself, obstacles never against each
  other, and any contact of the quad is a crash.
-->
<mujoco model="crazyflie2">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.002" gravity="0 0 -9.81" integrator="Euler"/>

  <custom>
    <!-- Constants that MJCF has no field for; quadsim.vehicle reads them from here. -->
    <numeric name="k_thrust" data="2.3e-8"/>          <!-- N/(rad/s)^2 [F] -->
    <numeric name="k_drag" data="7.8e-11"/>           <!-- N m/(rad/s)^2 [F] -->
    <numeric name="rotor_speed_min" data="0"/>        <!-- rad/s [F] -->
    <numeric name="rotor_speed_max" data="2500"/>     <!-- rad/s [F] -->
    <numeric name="arm_length" data="0.046"/>         <!-- m, centre to rotor axis [F][B] -->
  </custom>

  <default>
    <default class="cf">
      <geom contype="1" conaffinity="0" group="2" rgba="0.15 0.15 0.18 1" friction="0.8 0.005 0.0001"/>
      <default class="prop">
        <geom type="cylinder" size="0.0225 0.0012" rgba="0.85 0.85 0.9 0.45"/>  <!-- 45 mm props [B] -->
      </default>
      <general ctrlrange="0 0.14375" dyntype="filterexact" dynprm="0.015" gaintype="fixed" gainprm="1"
               biastype="none"/>
    </default>
  </default>

  <worldbody>
    <body name="quad" pos="0 0 0" childclass="cf">
      <freejoint name="root"/>
      <!-- 30 g, Ixx = Iyy = 1.43e-5 kg m^2 [F]. [F] gives Izz = 2.89e-5, which breaks the triangle
           inequality Izz <= Ixx + Iyy that every rigid body obeys (MuJoCo refuses it); Izz is set
           to its physical limit Ixx + Iyy = 2.86e-5 (a flat plate), 1% below [F]. -->
      <inertial pos="0 0 0" mass="0.030" diaginertia="1.43e-5 1.43e-5 2.86e-5"/>
      <!-- PCB and battery: 30 x 30 x 12 mm cuboid (Pfrommer's model [F]); 29 mm overall height [B] -->
      <geom name="quad_body" type="box" size="0.015 0.015 0.006"/>
      <geom name="quad_arm_a" type="capsule" fromto="-0.0325 -0.0325 0 0.0325 0.0325 0" size="0.0025"/>
      <geom name="quad_arm_b" type="capsule" fromto="-0.0325 0.0325 0 0.0325 -0.0325 0" size="0.0025"/>
      <!-- 7 mm coreless motors [B] under the props; props top out 14.5 mm above the centre -->
      <geom name="quad_motor1" type="cylinder" pos="0.0325 -0.0325 0" size="0.0035 0.008"/>
      <geom name="quad_motor2" type="cylinder" pos="-0.0325 -0.0325 0" size="0.0035 0.008"/>
      <geom name="quad_motor3" type="cylinder" pos="-0.0325 0.0325 0" size="0.0035 0.008"/>
      <geom name="quad_motor4" type="cylinder" pos="0.0325 0.0325 0" size="0.0035 0.008"/>
      <geom name="quad_prop1" class="prop" pos="0.0325 -0.0325 0.0133"/>
      <geom name="quad_prop2" class="prop" pos="-0.0325 -0.0325 0.0133"/>
      <geom name="quad_prop3" class="prop" pos="-0.0325 0.0325 0.0133"/>
      <geom name="quad_prop4" class="prop" pos="0.0325 0.0325 0.0133"/>
      <!-- Front marker so attitude is visible; visual only. -->
      <geom name="quad_nose" type="sphere" pos="0.018 0 0.004" size="0.004" rgba="0.9 0.2 0.2 1"
            contype="0" conaffinity="0" group="1"/>
      <!-- Rotor sites: M1 front-right, M2 back-right, M3 back-left, M4 front-left [B];
           46 mm from the centre [F]: 0.046 / sqrt(2) = 0.0325 m per axis. -->
      <site name="rotor1" pos="0.0325 -0.0325 0"/>
      <site name="rotor2" pos="-0.0325 -0.0325 0"/>
      <site name="rotor3" pos="-0.0325 0.0325 0"/>
      <site name="rotor4" pos="0.0325 0.0325 0"/>
      <site name="imu" pos="0 0 0"/>
    </body>
  </worldbody>

  <actuator>
    <!-- gear = [force xyz, torque xyz] in the rotor site frame: thrust along +z and the yaw
         reaction -s*gamma (s = +1 CCW: M1, M3; s = -1 CW: M2, M4) [F][B]. -->
    <general name="motor1" class="cf" site="rotor1" gear="0 0 1 0 0 -3.3913e-3"/>
    <general name="motor2" class="cf" site="rotor2" gear="0 0 1 0 0 3.3913e-3"/>
    <general name="motor3" class="cf" site="rotor3" gear="0 0 1 0 0 -3.3913e-3"/>
    <general name="motor4" class="cf" site="rotor4" gear="0 0 1 0 0 3.3913e-3"/>
  </actuator>

  <sensor>
    <gyro name="gyro" site="imu"/>
    <accelerometer name="accelerometer" site="imu"/>
  </sensor>
</mujoco>
