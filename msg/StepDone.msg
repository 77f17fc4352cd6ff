# A client of the simulator is done with a frame: sim_node's lockstep (~lockstep) starts
# the next control period only once every client that is stepping has said so, so a
# loaded machine slows simulated time down instead of making the clients late for it.
# header.stamp: the stamp of the newest frame (sample) the client has finished with.
Header header
# The set-points it has published on the sim's command/pose so far (the sim waits for
# them too: the topics are separate connections, in no common order).
uint64 pose_commands
# s between the frames it follows (a sample stream at a lower rate than the arm's);
# 0: every frame. The sim does not wait for frames the client will not see.
float64 interval
