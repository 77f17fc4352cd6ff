# What the robot asks a person to demonstrate, as published (latched) on
# /introspection/demonstration_request by the task runner's teacher (ros/teacher.py).
# The answer is one demonstration on /introspection/kinesthetic_demo
# (KinestheticDemo: START, SAMPLE..., STOP) with the same demo_id.

# stamp: time of the request. frame_id: reference frame of `start` and `goal`.
std_msgs/Header header

# Identifier the answer's KinestheticDemo messages must carry.
string demo_id

# The behaviour (task state) to recover and the anomaly that keeps coming back in it,
# e.g. "REACH" and "tool_collision".
string behaviour
string label

# Where the arm is now (the demonstration starts here) and the behaviour's goal
# (it should end there), end-effector poses: position [m], unit quaternion.
geometry_msgs/Pose start
geometry_msgs/Pose goal

# s the robot waits for the demonstration's STOP before giving up.
float64 timeout
