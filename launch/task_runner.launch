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
  <arg name="task" default="reach_back" doc="the task: a registered name (kitting, reach_back, ...) or package.module:attr of a TaskPlugin" />
  <arg name="skills" default="" doc="directory of the task's skills' DMPs (an experiment's DIR/skills); a task that makes them in code (reach_back) needs none" />
  <arg name="graph" default="" doc="YAML graph of the task's states (e.g. config/kitting_graph.yaml) built instead of the task's own state machine; empty: the task's" />
  <arg name="world_ns" default="/sim/world" doc="namespace of the task's world services (kitting: info, next_object, locate, release_pose)" />
  <arg name="reset_service" default="" doc="ResetSim service called before every run (/sim/reset: a fresh cell each run); empty: none" />
  <arg name="seed" default="-1" doc="with reset_service: run i starts in the cell of seed+i; -1: keep the cell's seed" />
  <arg name="reentry_service" default="" doc="ChooseReentry service asked where to resume while the counts are few (/sim/human/choose_reentry); empty: re-run the behaviour" />
  <arg name="injected_topic" default="" doc="InjectedAnomaly ground truth put into each run's outcome (/sim/injected_anomalies); empty: none" />
  <arg name="results" default="" doc="JSON file every run's outcome is written to when all runs are over; empty: none" />
  <arg name="exit_when_done" default="false" doc="the runner exits after the last run (with required: roslaunch ends too)" />
  <arg name="robot_ns" default="/sim" doc="namespace of the arm's topics (sample, command/*)" />
  <arg name="detectors" default="" doc="comma-separated detectors whose events count; empty: all" />
  <arg name="max_reverse_attempts" default="2" doc="reverse executions before a recurring anomaly asks for a demonstration" />
  <arg name="min_counts" default="3" doc="re-entry counts before the robot chooses without the human" />
  <arg name="pause" default="1.0" doc="s the arm holds before re-entering a behaviour" />
  <arg name="demo_timeout" default="120.0" doc="s a demonstration may take" />
  <arg name="wait_for_subscribers" default="0" doc="outcome subscribers to wait for before the first run" />
  <arg name="required" default="false" doc="roslaunch ends when the runner does" />
  <arg name="server_name" default="task" doc="the task's tree and status go out on /introspection/NAME/{structure,status} (the viewer reads them); empty: not published" />

  <arg name="machine" default="" doc="a machine declared with &lt;machine&gt; (e.g. in the file of demo.launch's machines:=) to run the node(s) on; empty: this one" />
  <node pkg="smach_introspection" type="task_runner_node.py" name="task_runner" machine="$(arg machine)" output="screen" required="$(arg required)">
    <param name="models" value="$(arg models)" />
    <param name="store" value="$(arg store)" />
    <param name="runs" value="$(arg runs)" type="int" />
    <param name="task" value="$(arg task)" type="str" />
    <param name="robot_ns" value="$(arg robot_ns)" />
    <param name="detectors" value="$(arg detectors)" type="str" />
    <param name="max_reverse_attempts" value="$(arg max_reverse_attempts)" type="int" />
    <param name="min_counts" value="$(arg min_counts)" type="int" />
    <param name="pause" value="$(arg pause)" type="double" />
    <param name="demo_timeout" value="$(arg demo_timeout)" type="double" />
    <param name="wait_for_subscribers" value="$(arg wait_for_subscribers)" type="int" />
    <param name="exit_when_done" value="$(arg exit_when_done)" />
    <param name="skills" value="$(arg skills)" type="str" />
    <param name="world_ns" value="$(arg world_ns)" type="str" />
    <param name="graph" value="$(arg graph)" type="str" />
    <param name="reset_service" value="$(arg reset_service)" type="str" />
    <param name="seed" value="$(arg seed)" type="int" />
    <param name="reentry_service" value="$(arg reentry_service)" type="str" />
    <param name="injected_topic" value="$(arg injected_topic)" type="str" />
    <param name="results" value="$(arg results)" type="str" />
    <param name="server_name" value="$(arg server_name)" type="str" />
  </node>
</launch>
