<!--
  A quad X of the 3DR Iris, written for windup from the published parameters of PX4's SITL Iris
  (PX4-SITL_gazebo-classic, models/iris/iris.sdf.jinja; values typed here, file not copied).
  Rotors are MuJoCo site actuators: ctrl is the rotor's thrust in newtons along the site's z axis,
  and the gear's last entry is the yaw moment per newton (reaction torque, sign by turning
  direction). windup.mujoco reads the effectiveness matrix from these sites; the motors' lag and
  slew are applied in its Python loop, so the actuators here are plain force sources.
-->
<mujoco model="iris_quad_x">
  <!-- 400 Hz: PX4's default rate-loop rate (IMU_GYRO_RATEMAX = 400). RK4 for the spin after a
       motor loss. -->
  <option timestep="0.0025" integrator="RK4" gravity="0 0 -9.81"/>
  <worldbody>
    <geom name="floor" type="plane" size="20 20 0.1" rgba="0.8 0.8 0.8 1"/>
    <body name="vehicle" pos="0 0 2">
      <freejoint name="root"/>
      <!-- base_link: mass 1.5 kg, ixx = iyy = 0.029125, izz = 0.055225 kg m^2 (iris.sdf);
           plus the four rotors' 0.005 kg each (iris.sdf rotor_N mass), lumped at the centre. -->
      <inertial pos="0 0 0" mass="1.52" diaginertia="0.029125 0.029125 0.055225"/>
      <!-- Collision box 0.47 x 0.47 x 0.11 m (iris.sdf base_link collision). -->
      <geom name="body" type="box" size="0.235 0.235 0.055" mass="0" rgba="0.2 0.2 0.2 1"
            contype="1" conaffinity="1"/>
      <!-- Rotor poses (iris.sdf, x forward, y left): rotor_0 (0.13, -0.22, 0.023) ccw,
           rotor_1 (-0.13, 0.20, 0.023) ccw, rotor_2 (0.13, 0.22, 0.023) cw,
           rotor_3 (-0.13, -0.20, 0.023) cw: PX4's quad X order (front right, rear left,
           front left, rear right). -->
      <site name="rotor0" pos="0.13 -0.22 0.023" size="0.12 0.005" type="cylinder" rgba="0 0.6 1 0.4"/>
      <site name="rotor1" pos="-0.13 0.20 0.023" size="0.12 0.005" type="cylinder" rgba="0 0.6 1 0.4"/>
      <site name="rotor2" pos="0.13 0.22 0.023" size="0.12 0.005" type="cylinder" rgba="1 0.5 0 0.4"/>
      <site name="rotor3" pos="-0.13 -0.20 0.023" size="0.12 0.005" type="cylinder" rgba="1 0.5 0 0.4"/>
      <site name="imu" pos="0 0 0"/>
    </body>
  </worldbody>
  <actuator>
    <!-- Thrust range: motorConstant 5.84e-06 N/(rad/s)^2 times maxRotVelocity 1100 rad/s squared
         = 7.0664 N (iris.sdf). Yaw moment: momentConstant 0.06 m (iris.sdf); a ccw rotor's
         reaction turns the body clockwise (negative about z up). -->
    <general name="motor0" site="rotor0" gear="0 0 1 0 0 -0.06" ctrllimited="true" ctrlrange="0 7.0664"/>
    <general name="motor1" site="rotor1" gear="0 0 1 0 0 -0.06" ctrllimited="true" ctrlrange="0 7.0664"/>
    <general name="motor2" site="rotor2" gear="0 0 1 0 0 0.06" ctrllimited="true" ctrlrange="0 7.0664"/>
    <general name="motor3" site="rotor3" gear="0 0 1 0 0 0.06" ctrllimited="true" ctrlrange="0 7.0664"/>
  </actuator>
  <custom>
    <!-- First-order motor lag time constants, rising and falling (iris.sdf timeConstantUp 0.0125 s,
         timeConstantDown 0.025 s), and the command slew limit in N/s: the full range in 0.1 s,
         this project's choice (PX4's MOT_SLEW_MAX defaults to off; no published Iris value). -->
    <numeric name="motor_tau_up" data="0.0125"/>
    <numeric name="motor_tau_down" data="0.025"/>
    <numeric name="motor_slew" data="70.664"/>
    <!-- motorConstant 5.84e-06 N/(rad/s)^2 and rotorDragCoefficient 0.000175 (iris.sdf): the
         Gazebo motor model's drag -|rotor speed| c v_across at each rotor, applied by the loop. -->
    <numeric name="motor_constant" data="5.84e-06"/>
    <numeric name="rotor_drag" data="0.000175"/>
  </custom>
</mujoco>
