<launch>
  <!-- The simulated cell (robot/sim) with the scene of task:= (default kitting) as the node /sim: sensor topics at 100 Hz of
       simulated time, pose/gripper/skill commands, ~inject_anomaly and ~reset services
       (see src/smach_introspection/ros/sim_node.py), the cell's world services under
       /sim/world/ and the simulated human's under /sim/human/ (ros/sim_world.py). Examples:
         roslaunch smach_introspection sim.launch
         roslaunch smach_introspection sim.launch use_sim_time:=true rate_factor:=5
         roslaunch smach_introspection sim.launch seed:=3 gui:=true     (needs a display)
         roslaunch smach_introspection sim.launch use_sim_time:=true lockstep:=true rate_factor:=0
           (as fast as the task and the monitors allow; introspection.launch lockstep:=true) -->
  <arg name="task" default="kitting" doc="the task whose scene the cell holds: a registered name or package.module:attr" />
  <arg name="rate_factor" default="1.0" doc="simulated s per wall s: 1 real time, 2 twice as fast, 0 as fast as possible" />
  <arg name="seed" default="" doc="seed of the run (sensor noise, objects); empty: the config file's" />
  <arg name="gui" default="false" doc="open pybullet's window (needs a display)" />
  <arg name="use_sim_time" default="false" doc="set /use_sim_time: every node follows the simulator's /clock" />
  <arg name="publish_clock" default="$(arg use_sim_time)" doc="publish simulated time on /clock" />
  <arg name="config" default="$(find smach_introspection)/config/sim.yaml" doc="simulator settings" />
  <arg name="command_timeout" default="0.5" doc="s without a pose command before the arm holds" />
  <arg name="lockstep" default="false" doc="wait for the clients' StepDone on /sim/step_done before each period (needs use_sim_time): a slow machine slows simulated time instead of making the task late" />
  <arg name="lockstep_timeout" default="0.5" doc="wall s of a client's silence after which lockstep no longer waits for it" />
  <arg name="objects" default="" doc="objects the simulated human hands over per episode; empty: the config file's" />
  <arg name="anomaly_rate" default="0.0" doc="probability of an anomaly per skill execution, drawn from anomaly_labels" />
  <arg name="anomaly_labels" default="" doc="comma-separated accidental anomalies anomaly_rate draws from; empty: all of the task's" />
  <arg name="persistent" default="false" doc="put the task's persistent obstacle in place in each episode, where the task plans it" />
  <arg name="simulated_teacher" default="false" doc="the simulated human answers demonstration requests on /introspection/kinesthetic_demo" />

  <param name="/use_sim_time" value="$(arg use_sim_time)" />

  <arg name="machine" default="" doc="a machine declared with &lt;machine&gt; (e.g. in the file of demo.launch's machines:=) to run the node(s) on; empty: this one" />
  <node pkg="smach_introspection" type="sim_node.py" name="sim" machine="$(arg machine)" output="screen" required="true">
    <param name="task" value="$(arg task)" type="str" />
    <param name="rate_factor" value="$(arg rate_factor)" />
    <param if="$(eval seed != '')" name="seed" value="$(arg seed)" />
    <param name="gui" value="$(arg gui)" />
    <param name="publish_clock" value="$(arg publish_clock)" />
    <param name="config" value="$(arg config)" />
    <param name="command_timeout" value="$(arg command_timeout)" />
    <param name="lockstep" value="$(arg lockstep)" />
    <param name="lockstep_timeout" value="$(arg lockstep_timeout)" type="double" />
    <param if="$(eval objects != '')" name="objects" value="$(arg objects)" type="int" />
    <param name="anomaly_rate" value="$(arg anomaly_rate)" type="double" />
    <param name="anomaly_labels" value="$(arg anomaly_labels)" type="str" />
    <param name="persistent" value="$(arg persistent)" />
    <param name="simulated_teacher" value="$(arg simulated_teacher)" />
  </node>
</launch>
