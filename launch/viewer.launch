<launch>
  <!-- The live viewer: a web page served by this node, showing the running task's graph
       (active state highlighted, learned recovery nodes marked), the anomaly events with
       their diagnosis, and the log-likelihood against its threshold. Example:
         roslaunch smach_introspection viewer.launch      (then open http://127.0.0.1:8765/)
       It reads /introspection/SERVER_NAME/{structure,status} (the task runner publishes
       them) and the introspection node's anomaly and log-likelihood topics. -->
  <arg name="server_name" default="task" doc="the IntrospectionServer whose task is shown (the task runner's ~server_name)" />
  <arg name="host" default="127.0.0.1" doc="address to serve on: 127.0.0.1 this machine only; 0.0.0.0 every interface (anyone on the network can then watch)" />
  <arg name="port" default="8765" doc="port of the page; 0 = any free port (logged)" />
  <arg name="anomaly_topic" default="/introspection/anomaly" doc="AnomalyEvent topic" />
  <arg name="diagnosis_topic" default="/introspection/diagnosis" doc="the same events again with their diagnosis (the task runner's)" />
  <arg name="loglik_topic" default="/introspection/loglik" doc="log-likelihood of the running skill (std_msgs/Float64)" />
  <arg name="threshold_topic" default="/introspection/loglik_threshold" doc="its threshold (std_msgs/Float64)" />
  <arg name="history" default="2000" doc="log-likelihood points the page shows" />
  <arg name="collapse" default="IntrospectiveSkill" doc="container kinds drawn as one node each (comma separated; an introspective skill's motion and monitor are one box); empty: every state" />
  <arg name="hide_outcomes" default="preempted" doc="outcomes whose edges to a container's outcome are left out (comma separated); empty: every edge" />

  <arg name="machine" default="" doc="a machine declared with &lt;machine&gt; (e.g. in the file of demo.launch's machines:=) to run the node(s) on; empty: this one" />
  <node pkg="smach_introspection" type="viewer_node.py" name="viewer" machine="$(arg machine)" output="screen">
    <param name="server_name" value="$(arg server_name)" type="str" />
    <param name="host" value="$(arg host)" type="str" />
    <param name="port" value="$(arg port)" type="int" />
    <param name="anomaly_topic" value="$(arg anomaly_topic)" />
    <param name="diagnosis_topic" value="$(arg diagnosis_topic)" />
    <param name="loglik_topic" value="$(arg loglik_topic)" />
    <param name="threshold_topic" value="$(arg threshold_topic)" />
    <param name="history" value="$(arg history)" type="int" />
    <param name="collapse" value="$(arg collapse)" type="str" />
    <param name="hide_outcomes" value="$(arg hide_outcomes)" type="str" />
  </node>
</launch>
