# The simulated cell (src/smach_introspection/robot/sim), read once by
# SimConfig.from_yaml(). Every key is optional (SimConfig's defaults are these values);
# unknown keys are errors. One seed names a run: sensor noise and object specs.
seed: 0
gui: false                 # pybullet's window (needs a display)
realtime: false            # with the GUI: pace sim time to the wall clock

# rates: see robot/sim/__init__.py for why
physics_dt: 0.005          # s, 200 Hz fixed physics step (0.0025: finer, ~2x the cost)
control_period: 0.01       # s, 100 Hz commands and sensor frames (a multiple of physics_dt)
solver_iterations: 50
gravity: 9.81              # m/s^2

# arm: Cartesian set-points -> IK -> joint position servos (Franka torque limits)
servo_time_constant: 0.02  # s
max_linear_speed: 1.0      # m/s: set-points further per period are approached at this speed
max_angular_speed: 2.0     # rad/s

# gripper (Franka Hand: 70 N continuous, 0.08 m stroke)
gripper_max_force: 70.0    # N per finger = squeeze force
gripper_speed: 0.05        # m/s per finger
finger_friction: 1.0       # rubber pads

settle_time: 0.3           # s at home before the start-up tare
tare_frames: 20            # frames averaged by a tare
table_friction: 0.5
objects: 6                 # objects a scene that draws them per seed makes (kitting's)

noise:                     # standard deviations unless said otherwise; 0 turns one off
  force: 0.1               # N, white (Robotiq FT 300 signal noise)
  torque: 0.005            # N m
  force_offset: 2.0        # N, random start-up offset per axis, removed by the tare
  torque_offset: 0.1       # N m
  force_drift: 0.005       # N/sqrt(s), random-walk bias drift
  torque_drift: 0.0002     # N m/sqrt(s)
  ft_lowpass_hz: 0.0       # first-order low-pass on the wrench; 0 = off
  position: 0.0001         # m, TCP position
  orientation: 0.001       # rad, TCP orientation (a random small rotation)
  linear_velocity: 0.001   # m/s
  angular_velocity: 0.005  # rad/s
  joint_position: 0.0001   # rad
  joint_velocity: 0.001    # rad/s
  joint_effort: 0.05       # N m
  gripper_width: 0.0001    # m
  tactile: 0.01            # N per taxel, white
  tactile_gain_spread: 0.05  # fixed per-taxel sensitivity spread (relative)
  tactile_threshold: 0.04  # N, dead band: below reads 0
  tactile_saturation: 25.0 # N per taxel
  tactile_lowpass_hz: 0.0  # 0 = off
