<!--
  Two-link planar arm for vbpsmc-gym, written after MuJoCo Menagerie conventions.

  The arm moves in the horizontal x-y plane (hinge axes along +z), so gravity
  does not load the joints. Base at the origin, both links 0.3 m long, elbow
  bending counter-clockwise (q2 > 0). See models/README.md for where every
  number comes from.
-->
<mujoco model="planar_arm">
  <compiler angle="radian" autolimits="true"/>

  <!-- 1 ms: the servo of the paper (Kikuuwe et al.) runs at T = 0.001 s. -->
  <option timestep="0.001" integrator="implicitfast"/>

  <!--
    The scene's size for visualisation (free camera, clipping planes, shadows): the arm (reach
    0.6 m) and the floor around it. Given explicitly, because MuJoCo would compute it from
    every body, the obstacle parked 10 m away included.
  -->
  <statistic center="0 0.25 0.1" extent="1"/>

  <visual>
    <global offwidth="640" offheight="480"/>
  </visual>

  <default>
    <default class="planar_arm">
      <!-- Arm geoms only collide with things whose contype matches (the obstacle). -->
      <geom contype="0" conaffinity="1" density="0" rgba="0.75 0.75 0.8 1"/>
      <joint type="hinge" axis="0 0 1"/>
      <default class="shoulder">
        <!--
          Harmonic-drive reflected rotor inertia J_rotor * N^2: a 400 W-class AC servo
          rotor (~0.8e-4 kg m^2 with encoder and brake) through a 100:1 harmonic drive
          gives 0.8 kg m^2. Viscous damping 1 N m s/rad stands for gear friction.
          Torque limit: repeated peak torque of a size-20 100:1 harmonic drive (82 N m).
        -->
        <joint armature="0.8" damping="1.0" range="-0.7 2.4"/>
        <motor ctrlrange="-82 82"/>
      </default>
      <default class="elbow">
        <!--
          200/400 W-class rotor (~0.5e-4 kg m^2) through 100:1: 0.5 kg m^2. The paper's gains
          applied per joint (B = 600 N m s/rad at T = 1 ms) need an effective inertia above
          (2BT + KT^2)/4 = 0.32 kg m^2 to be stable (models/README.md): 0.5 keeps a margin
          everywhere.
          Torque limit: repeated peak torque of a size-17 100:1 harmonic drive (54 N m).
          The range keeps the elbow away from the stretched (q2 = 0) and folded (q2 = pi)
          singular configurations.
        -->
        <joint armature="0.5" damping="1.0" range="0.3 2.6"/>
        <motor ctrlrange="-54 54"/>
      </default>
    </default>
  </default>

  <asset>
    <texture name="grid" type="2d" builtin="checker" width="512" height="512"
      rgb1="0.2 0.3 0.4" rgb2="0.15 0.25 0.35"/>
    <material name="grid" texture="grid" texrepeat="8 8" reflectance="0.1"/>
  </asset>

  <worldbody>
    <light name="top_light" pos="0 0.3 2" dir="0 0 -1" directional="true"/>
    <camera name="top" pos="0 0.3 1.4" xyaxes="1 0 0 0 1 0"/>
    <!-- Visual floor only: it collides with nothing. -->
    <geom name="floor" type="plane" size="1 1 0.05" material="grid" contype="0" conaffinity="0"/>

    <body name="base" pos="0 0 0.1" childclass="planar_arm">
      <geom name="base" type="cylinder" size="0.05 0.05" rgba="0.3 0.3 0.3 1" contype="0" conaffinity="0"/>
      <body name="upper_arm">
        <joint name="shoulder" class="shoulder"/>
        <!-- 1.5 kg aluminium link, centre of mass at mid-length. -->
        <inertial pos="0.15 0 0" mass="1.5" diaginertia="0.0015 0.0118 0.0118"/>
        <geom name="upper_arm" type="capsule" fromto="0 0 0 0.3 0 0" size="0.03"/>
        <body name="forearm" pos="0.3 0 0">
          <joint name="elbow" class="elbow"/>
          <!-- 1.0 kg link plus a 0.5 kg tool at the tip: m = 1.5 kg, com at 0.2 m. -->
          <inertial pos="0.2 0 0" mass="1.5" diaginertia="0.0008 0.0155 0.0155"/>
          <geom name="forearm" type="capsule" fromto="0 0 0 0.3 0 0" size="0.025"/>
          <geom name="tool" type="sphere" pos="0.3 0 0" size="0.03" rgba="0.9 0.5 0.1 1"/>
          <site name="end_effector" pos="0.3 0 0" size="0.01" rgba="1 0 0 1"/>
        </body>
      </body>
    </body>

    <!-- Goal marker: a mocap body, so it is not part of qpos. -->
    <body name="goal" mocap="true" pos="0 0.375 0.1">
      <site name="goal" type="sphere" size="0.02" rgba="0.1 0.9 0.1 0.6"/>
    </body>

    <!--
      Obstacle for contact events: a mocap box that only the arm collides with.
      Parked in the arm's plane 10 m away (out of reach and out of the top camera's view) until
      an env places it. In the plane, not below it: MuJoCo's broadphase diagonalises the
      covariance of all body geom positions at every step (mju_eig3), and with the parked box
      far out along x that converges in fewer iterations whatever the arm's configuration:
      the physics of an env step costs ~9% less than with the box 1 m below the arm (make bench).
    -->
    <body name="obstacle" mocap="true" pos="10 0 0.1">
      <geom name="obstacle" type="box" size="0.02 0.1 0.05" contype="1" conaffinity="0"
        rgba="0.8 0.2 0.2 1"/>
    </body>
  </worldbody>

  <actuator>
    <!-- Torque motors (gear 1: ctrl is joint torque in N m), named after their joints. -->
    <motor name="shoulder" joint="shoulder" class="shoulder"/>
    <motor name="elbow" joint="elbow" class="elbow"/>
  </actuator>

  <sensor>
    <!--
      Contacts with the obstacle, computed by MuJoCo after the constraint solve of each step:
      "found" is the number of contacts, "force" the net contact force in the world frame
      (reduce="netforce"), so that a link wedged against two faces is not counted twice.
    -->
    <contact name="obstacle_contact" geom1="obstacle" data="found force" reduce="netforce" num="1"/>
  </sensor>

  <keyframe>
    <!-- End effector at the workspace centre (0, 0.375) m, elbow at 1.7913 rad. -->
    <key name="home" qpos="0.675132 1.791330" mpos="0 0.375 0.1 10 0 0.1"/>
  </keyframe>
</mujoco>
