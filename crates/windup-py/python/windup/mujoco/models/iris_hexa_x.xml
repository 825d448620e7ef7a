<!--
  A hexa X of the 3DR Iris's class, written for windup: the Iris's body and motors (PX4's SITL
  Iris, PX4-SITL_gazebo-classic models/iris/iris.sdf.jinja; values typed here, file not copied)
  on six arms in PX4's hexa X layout (PX4 airframe reference, "Hexarotor x": motor 1 right cw,
  2 left ccw, 3 front left cw, 4 rear right ccw, 5 front right ccw, 6 rear left cw). No such
  vehicle is published with these numbers; its geometry is this project's choice, as noted.
  Rotors are site actuators: ctrl is thrust in newtons along the site's z, the gear's last entry
  the yaw moment per newton. Lag and slew are applied in windup.mujoco's Python loop.
-->
<mujoco model="iris_hexa_x">
  <!-- 400 Hz: PX4's default rate-loop rate (IMU_GYRO_RATEMAX = 400). -->
  <option timestep="0.0025" integrator="RK4" gravity="0 0 -9.81"/>
  <worldbody>
    <geom name="floor" type="plane" size="20 20 0.1" rgba="0.8 0.8 0.8 1"/>
    <body name="vehicle" pos="0 0 2">
      <freejoint name="root"/>
      <!-- The Iris's base_link (1.5 kg; 0.029125, 0.029125, 0.055225 kg m^2, iris.sdf) plus six
           of its 0.005 kg rotors, lumped at the centre. -->
      <inertial pos="0 0 0" mass="1.53" diaginertia="0.029125 0.029125 0.055225"/>
      <geom name="body" type="box" size="0.235 0.235 0.055" mass="0" rgba="0.2 0.2 0.2 1"/>
      <!-- Arm radius 0.25 m: the Iris's rotors sit 0.256 m (front) and 0.239 m (rear) from its
           centre (iris.sdf rotor poses). Angles 90, 270, 330, 150, 30, 210 degrees clockwise from
           forward (PX4 order); x forward, y left, z up; rotor height 0.023 m as on the Iris. -->
      <site name="rotor0" pos="0 -0.25 0.023" size="0.12 0.005" type="cylinder" rgba="1 0.5 0 0.4"/>
      <site name="rotor1" pos="0 0.25 0.023" size="0.12 0.005" type="cylinder" rgba="0 0.6 1 0.4"/>
      <site name="rotor2" pos="0.2165 0.125 0.023" size="0.12 0.005" type="cylinder" rgba="1 0.5 0 0.4"/>
      <site name="rotor3" pos="-0.2165 -0.125 0.023" size="0.12 0.005" type="cylinder" rgba="0 0.6 1 0.4"/>
      <site name="rotor4" pos="0.2165 -0.125 0.023" size="0.12 0.005" type="cylinder" rgba="0 0.6 1 0.4"/>
      <site name="rotor5" pos="-0.2165 0.125 0.023" size="0.12 0.005" type="cylinder" rgba="1 0.5 0 0.4"/>
      <site name="imu" pos="0 0 0"/>
    </body>
  </worldbody>
  <actuator>
    <!-- The Iris's motors (iris.sdf): 5.84e-06 N/(rad/s)^2 x (1100 rad/s)^2 = 7.0664 N, yaw
         moment 0.06 m per newton; cw rotors turn the body counter-clockwise (+z). -->
    <general name="motor0" site="rotor0" gear="0 0 1 0 0 0.06" ctrllimited="true" ctrlrange="0 7.0664"/>
    <general name="motor1" site="rotor1" gear="0 0 1 0 0 -0.06" ctrllimited="true" ctrlrange="0 7.0664"/>
    <general name="motor2" site="rotor2" gear="0 0 1 0 0 0.06" ctrllimited="true" ctrlrange="0 7.0664"/>
    <general name="motor3" site="rotor3" gear="0 0 1 0 0 -0.06" ctrllimited="true" ctrlrange="0 7.0664"/>
    <general name="motor4" site="rotor4" gear="0 0 1 0 0 -0.06" ctrllimited="true" ctrlrange="0 7.0664"/>
    <general name="motor5" site="rotor5" gear="0 0 1 0 0 0.06" ctrllimited="true" ctrlrange="0 7.0664"/>
  </actuator>
  <custom>
    <!-- Motor lag (iris.sdf timeConstantUp 0.0125 s, timeConstantDown 0.025 s) and the command
         slew limit, full range in 0.1 s (this project's choice). -->
    <numeric name="motor_tau_up" data="0.0125"/>
    <numeric name="motor_tau_down" data="0.025"/>
    <numeric name="motor_slew" data="70.664"/>
    <!-- motorConstant 5.84e-06 N/(rad/s)^2 and rotorDragCoefficient 0.000175 (iris.sdf): the
         Gazebo motor model's drag -|rotor speed| c v_across at each rotor, applied by the loop. -->
    <numeric name="motor_constant" data="5.84e-06"/>
    <numeric name="rotor_drag" data="0.000175"/>
  </custom>
</mujoco>
