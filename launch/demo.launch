<launch>
  <!-- A task live (task:=NAME, a registered name or package.module:attr; default kitting),
       every part a node on one master: the simulated cell with its human and anomalies on
       a schedule (sim), the introspection side (redis, multimodal, introspection,
       diagnosis), the task runner with the recovery manager and the task's introspection
       server, and the web viewer (http://127.0.0.1:8765/). The models and the skills' DMPs
       come from the task's `smach-introspection experiment` (its options task NAME, out DIR):

         roslaunch smach_introspection demo.launch experiment:=$PWD/runs/kitting
         roslaunch smach_introspection demo.launch experiment:=$PWD/runs/kitting gui:=true rate_factor:=1
         roslaunch smach_introspection demo.launch experiment:=DIR persistent:=false anomaly_rate:=0.5

       `smach-introspection demo` (make demo TASK=NAME) runs the experiment when DIR has no models,
       this launch file for a few runs, and prints what happened.

       A real arm instead of the simulator: sim:=false robot_ns:=/my_arm world_ns:=/my_cell
       reset_service:= reentry_service:= injected_topic:= . The arm's driver must publish the
       topics the sim node does under robot_ns (wrench, pose, twist, tactile/left|right,
       gripper/width, external_torques) and follow robot_ns/command/{pose,gripper,skill_tag};
       the cell's perception must offer the task's world services under world_ns (kitting's
       srv/WorldInfo, NextObject, LocateObject, ReleasePose; a pose world's, as assembly's,
       srv/WorldPoses on world_ns/poses); a person teaches on
       /introspection/kinesthetic_demo (msg/KinestheticDemo) when asked on
       /introspection/demonstration_request.

       Over several machines: declare them in a launch file of <machine> tags, e.g.
         <launch>
           <machine name="rig" address="rig.local" user="robot" env-loader="/opt/si/env.sh" />
         </launch>
       and name it and where each part runs:
         machines:=$PWD/machines.launch sim_machine:=rig introspection_machine:=rig
       roslaunch starts those nodes there over ssh (the env-loader sets up ROS and this
       package there and runs its arguments; ROS_MASTER_URI must reach this master from
       there). The four introspection nodes run together: they share the redis one of
       them starts (or redis_url:=redis://HOST:6379/0 of a Redis they all reach). -->
  <arg name="task" default="kitting" doc="the task: a registered name or package.module:attr of a TaskPlugin" />
  <arg name="experiment" default="$(optenv SMACH_INTROSPECTION_EXPERIMENT)" doc="output directory of the task's smach-introspection experiment (its models/bundle and skills)" />
  <arg name="models" default="$(arg experiment)/models/bundle" doc="models directory (default: the experiment's)" />
  <arg name="skills" default="$(arg experiment)/skills" doc="the skills' DMPs (default: the experiment's)" />
  <arg name="runs" default="3" doc="how many times the task runs" />
  <arg name="store" default="" doc="directory of what recovery learned, kept across runs and launches; empty: kept in memory for this launch only" />
  <arg name="results" default="" doc="JSON file the runs' outcomes are written to at the end; empty: none" />
  <arg name="exit_when_done" default="false" doc="roslaunch ends after the last run (else the nodes and the viewer stay up)" />

  <arg name="sim" default="true" doc="start the simulated cell; false: a real arm's driver and cell provide robot_ns and world_ns" />
  <arg name="gui" default="false" doc="open pybullet's window (needs a display)" />
  <arg name="use_sim_time" default="true" doc="every node follows the simulator's /clock (needed for lockstep)" />
  <arg name="lockstep" default="$(arg use_sim_time)" doc="the simulator waits for the task and the introspection node each period: a loaded machine slows simulated time down instead of making the task late" />
  <arg name="rate_factor" default="0" doc="simulated s per wall s: 1 real time, 0 as fast as the nodes keep up (with lockstep)" />
  <arg name="seed" default="100" doc="run i is a fresh cell of seed+i" />
  <arg name="objects" default="4" doc="objects the human hands over per run" />
  <arg name="anomaly_rate" default="0.2" doc="probability of an accidental anomaly per skill execution" />
  <arg name="anomaly_labels" default="" doc="the accidental anomalies drawn, comma-separated; empty: all of the task's" />
  <arg name="persistent" default="true" doc="put the task's persistent obstacle in place in each run, where the task plans it: taught once, then passed" />

  <arg name="robot_ns" default="/sim" doc="namespace of the arm's topics" />
  <arg name="robot" default="sim" doc="robot name in Redis: streams ROBOT/raw and ROBOT/features/SKILL" />
  <arg name="world_ns" default="$(arg robot_ns)/world" doc="namespace of the cell's world services" />
  <arg name="graph" default="" doc="YAML graph of the task's states built instead of the task's own state machine (e.g. config/kitting_graph.yaml); empty: the task's" />
  <arg name="reset_service" default="$(arg robot_ns)/reset" doc="ResetSim called before each run; empty: none (a real cell)" />
  <arg name="reentry_service" default="$(arg robot_ns)/human/choose_reentry" doc="ChooseReentry the task asks where to resume while its counts are few; empty: re-run the behaviour" />
  <arg name="injected_topic" default="$(arg robot_ns)/injected_anomalies" doc="ground truth of the injected anomalies for the outcomes; empty: none" />
  <arg name="redis_url" default="" doc="use this Redis instead of starting a private redis-server" />
  <arg name="detectors" default="gradient,level.gradient,level.end_state" doc="detectors whose events stop a skill" />
  <arg name="max_reverse_attempts" default="2" doc="reverse executions before a recurring anomaly asks for a demonstration" />
  <arg name="demo_timeout" default="120.0" doc="s a demonstration may take" />

  <arg name="viewer" default="true" doc="serve the live web viewer" />
  <arg name="viewer_host" default="127.0.0.1" doc="the viewer's address (0.0.0.0: every interface)" />
  <arg name="viewer_port" default="8765" doc="the viewer's port (0: any free one, logged)" />

  <arg name="machines" default="" doc="a launch file of &lt;machine&gt; tags to run parts of the system on; empty: everything here" />
  <arg name="sim_machine" default="" doc="machine of the sim node (one of machines:=); empty: this one" />
  <arg name="introspection_machine" default="" doc="machine of redis, multimodal, introspection and diagnosis" />
  <arg name="task_machine" default="" doc="machine of the task runner (recovery manager, introspection server)" />
  <arg name="viewer_machine" default="" doc="machine of the viewer" />
  <include if="$(eval arg('machines') != '')" file="$(arg machines)" />

  <include if="$(arg sim)" file="$(find smach_introspection)/launch/sim.launch">
    <arg name="task" value="$(arg task)" />
    <arg name="rate_factor" value="$(arg rate_factor)" />
    <arg name="seed" value="$(arg seed)" />
    <arg name="gui" value="$(arg gui)" />
    <arg name="use_sim_time" value="$(arg use_sim_time)" />
    <arg name="lockstep" value="$(arg lockstep)" />
    <arg name="objects" value="$(arg objects)" />
    <arg name="anomaly_rate" value="$(arg anomaly_rate)" />
    <arg name="anomaly_labels" value="$(arg anomaly_labels)" />
    <arg name="persistent" value="$(arg persistent)" />
    <arg name="simulated_teacher" value="true" />
    <arg name="machine" value="$(arg sim_machine)" />
  </include>
  <param unless="$(arg sim)" name="/use_sim_time" value="$(arg use_sim_time)" />

  <include file="$(find smach_introspection)/launch/introspection.launch">
    <arg name="models" value="$(arg models)" />
    <arg name="robot" value="$(arg robot)" />
    <arg name="robot_ns" value="$(arg robot_ns)" />
    <arg name="redis_url" value="$(arg redis_url)" />
    <arg name="lockstep" value="$(arg lockstep)" />
    <arg name="machine" value="$(arg introspection_machine)" />
  </include>

  <include file="$(find smach_introspection)/launch/task_runner.launch">
    <arg name="task" value="$(arg task)" />
    <arg name="models" value="$(arg models)" />
    <arg name="skills" value="$(arg skills)" />
    <arg name="store" value="$(arg store)" />
    <arg name="runs" value="$(arg runs)" />
    <arg name="robot_ns" value="$(arg robot_ns)" />
    <arg name="world_ns" value="$(arg world_ns)" />
    <arg name="graph" value="$(arg graph)" />
    <arg name="reset_service" value="$(arg reset_service)" />
    <arg name="seed" value="$(arg seed)" />
    <arg name="reentry_service" value="$(arg reentry_service)" />
    <arg name="injected_topic" value="$(arg injected_topic)" />
    <arg name="results" value="$(arg results)" />
    <arg name="detectors" value="$(arg detectors)" />
    <arg name="max_reverse_attempts" value="$(arg max_reverse_attempts)" />
    <arg name="demo_timeout" value="$(arg demo_timeout)" />
    <arg name="exit_when_done" value="$(arg exit_when_done)" />
    <arg name="required" value="$(arg exit_when_done)" />
    <arg name="machine" value="$(arg task_machine)" />
  </include>

  <include if="$(arg viewer)" file="$(find smach_introspection)/launch/viewer.launch">
    <arg name="host" value="$(arg viewer_host)" />
    <arg name="port" value="$(arg viewer_port)" />
    <arg name="machine" value="$(arg viewer_machine)" />
  </include>
</launch>
