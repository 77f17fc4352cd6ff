<launch>
  <!-- The task runner: a task whose skills run inside introspection containers, with the
       recovery manager (ros/task_runner_node.py). Needs the arm's topics (sim.launch) and
       the introspection nodes (introspection.launch) with the same models. Example:
         roslaunch smach_introspection task_runner.launch models:=$PWD/models store:=$PWD/store runs:=5
       Out: /task_runner/outcome (JSON per run), /task_runner/done (latched JSON);
       demonstrations are requested on /introspection/demonstration_request and read
       from /introspection/kinesthetic_demo. -->
  <arg name="models" doc="models directory written by smach-introspection train (required)" />
  <arg name="store" default="" doc="directory of what recovery learned (kept across runs and restarts); empty: nothing kept" />
  <arg name="runs" default="1" doc="how many times the task runs" />
  <arg name="task" default="reach_back" doc="the task (reach_back)" />
  <arg name="robot_ns" default="/sim" doc="namespace of the arm's topics (sample, command/*)" />
  <arg name="detectors" default="" doc="comma-separated detectors whose events count; empty: all" />
  <arg name="max_reverse_attempts" default="2" doc="reverse executions before a recurring anomaly asks for a demonstration" />
  <arg name="min_counts" default="3" doc="re-entry counts before the robot chooses without the human" />
  <arg name="pause" default="1.0" doc="s the arm holds before re-entering a behaviour" />
  <arg name="demo_timeout" default="120.0" doc="s a demonstration may take" />
  <arg name="wait_for_subscribers" default="0" doc="outcome subscribers to wait for before the first run" />
  <arg name="required" default="false" doc="roslaunch ends when the runner does" />
  <arg name="server_name" default="task" doc="the task's tree and status go out on /introspection/NAME/{structure,status} (the viewer reads them); empty: not published" />

  <node pkg="smach_introspection" type="task_runner_node.py" name="task_runner" output="screen" required="$(arg required)">
    <param name="models" value="$(arg models)" />
    <param name="store" value="$(arg store)" />
    <param name="runs" value="$(arg runs)" type="int" />
    <param name="task" value="$(arg task)" />
    <param name="robot_ns" value="$(arg robot_ns)" />
    <param name="detectors" value="$(arg detectors)" type="str" />
    <param name="max_reverse_attempts" value="$(arg max_reverse_attempts)" type="int" />
    <param name="min_counts" value="$(arg min_counts)" type="int" />
    <param name="pause" value="$(arg pause)" type="double" />
    <param name="demo_timeout" value="$(arg demo_timeout)" type="double" />
    <param name="wait_for_subscribers" value="$(arg wait_for_subscribers)" type="int" />
    <param name="exit_when_done" value="false" />
    <param name="server_name" value="$(arg server_name)" type="str" />
  </node>
</launch>
