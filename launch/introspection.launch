<launch>
  <!-- The introspection side, under /introspection: the sample buffer's Redis (redis),
       raw topics -> features and samples (multimodal), skill monitors and anomaly events
       (introspection), and the classify service (diagnosis). Models come from
       `smach-introspection train` (its options dataset DIR and out MODELS_DIR). Examples (with the simulator: roslaunch smach_introspection sim.launch):
         roslaunch smach_introspection introspection.launch models:=$PWD/models
         roslaunch smach_introspection introspection.launch models:=$PWD/models robot_ns:=/my_arm robot:=arm1
       Topics: /introspection/sample, /introspection/anomaly, /introspection/loglik,
       /introspection/loglik_threshold, /introspection/identified_skill; service
       /introspection/classify; Redis URL on /introspection/redis/url (latched). -->
  <arg name="models" doc="models directory written by smach-introspection train (required)" />
  <arg name="robot" default="robot" doc="robot name: Redis streams robot/raw and robot/features/SKILL" />
  <arg name="robot_ns" default="/sim" doc="namespace of the raw topics (wrench, pose, twist, tactile/left|right, gripper/width, external_torques, command/active_skill)" />
  <arg name="rate" default="0" doc="sample rate in Hz; 0: the rate the models were trained at" />
  <arg name="stale_after" default="0.2" doc="s without a message before a stream counts as stale" />
  <arg name="redis_url" default="" doc="use this Redis instead of starting a private redis-server" />
  <arg name="task_path" default="" doc="task path put into the anomaly events" />
  <arg name="classify_timeout" default="2.0" doc="s (wall) the classify service waits beyond the window's end" />
  <arg name="lockstep" default="false" doc="the introspection node reports each sample done on robot_ns/step_done, for a sim in lockstep (sim.launch lockstep:=true)" />

  <arg name="machine" default="" doc="a machine declared with &lt;machine&gt; (e.g. in the file of demo.launch's machines:=) to run the node(s) on; empty: this one" />
  <group ns="introspection">
    <node pkg="smach_introspection" type="redis_node.py" name="redis" machine="$(arg machine)" output="screen" required="true">
      <param name="redis_url" value="$(arg redis_url)" />
    </node>

    <node pkg="smach_introspection" type="multimodal_node.py" name="multimodal" machine="$(arg machine)" output="screen" required="true">
      <param name="models" value="$(arg models)" />
      <param name="robot" value="$(arg robot)" />
      <param name="rate" value="$(arg rate)" type="double" />
      <param name="stale_after" value="$(arg stale_after)" type="double" />
      <param name="wrench_topic" value="$(arg robot_ns)/wrench" />
      <param name="pose_topic" value="$(arg robot_ns)/pose" />
      <param name="twist_topic" value="$(arg robot_ns)/twist" />
      <param name="tactile_left_topic" value="$(arg robot_ns)/tactile/left" />
      <param name="tactile_right_topic" value="$(arg robot_ns)/tactile/right" />
      <param name="gripper_topic" value="$(arg robot_ns)/gripper/width" />
      <param name="skill_topic" value="$(arg robot_ns)/command/active_skill" />
      <param name="skill_tag_topic" value="$(arg robot_ns)/command/skill_tag" />
      <param name="external_torque_topic" value="$(arg robot_ns)/external_torques" />
    </node>

    <node pkg="smach_introspection" type="introspection_node.py" name="introspection" machine="$(arg machine)" output="screen" required="true">
      <param name="models" value="$(arg models)" />
      <param name="task_path" value="$(arg task_path)" />
      <param if="$(arg lockstep)" name="step_done_topic" value="$(arg robot_ns)/step_done" />
    </node>

    <node pkg="smach_introspection" type="diagnosis_node.py" name="diagnosis" machine="$(arg machine)" output="screen" required="true">
      <param name="models" value="$(arg models)" />
      <param name="robot" value="$(arg robot)" />
      <param name="timeout" value="$(arg classify_timeout)" type="double" />
    </node>
  </group>
</launch>
