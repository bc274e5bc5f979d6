<?xml version="1.0" encoding="UTF-8"?>
<!--
  SROS2 access control for modal_servo (docs/robot.md, "Who may move the arm").

  Three enclaves:
    /modal_servo/servo     servo_node: reads the cloud, the pose, the goal and the deadman,
                           publishes the twist, its status and diagnostics, serves its triggers
                           and the servo_to_shape action
    /modal_servo/sensors   the camera side: segmenter_node and whatever publishes points and
                           ee_pose (a camera driver, a robot state publisher)
    /modal_servo/operator  the processes allowed to call start, stop, capture_goal and reset,
                           to send servo_to_shape goals, and to hold the deadman (enable): the
                           operator's, and task_runner (staged tasks: stop, capture_goal,
                           parameters, servo_to_shape; it serves run_task and regrasped)

  Nothing else on the domain may publish points, goal_points or enable, nor call the servo's
  services or its action. A driver that publishes points or ee_pose itself (a camera without the segmenter, a
  robot state publisher) needs a profile of its own here, under its node name. Names are as the
  nodes run without a namespace or remaps; edit them if yours differ. docs/robot.md (SROS2) has the
  commands that turn this file into keys; test/test_sros2_policy.py checks that every topic and
  service the nodes open is granted here.
-->
<policy version="0.2.0">
  <enclaves>
    <enclave path="/modal_servo/servo">
      <profiles>
        <profile ns="/" node="modal_servo">
          <topics subscribe="ALLOW">
            <topic>points</topic>
            <topic>ee_pose</topic>
            <topic>goal_points</topic>
            <topic>enable</topic>
            <topic>tf</topic>
            <topic>tf_static</topic>
            <topic>servo_node/status</topic>
            <topic>parameter_events</topic>
          </topics>
          <topics publish="ALLOW">
            <topic>twist_cmd</topic>
            <topic>servo_node/delta_twist_cmds</topic>
            <topic>~/status</topic>
            <topic>~/servo_status</topic>
            <topic>~/graph_points</topic>
            <topic>diagnostics</topic>
            <topic>rosout</topic>
            <topic>parameter_events</topic>
          </topics>
          <actions execute="ALLOW">
            <action>~/servo_to_shape</action>
          </actions>
          <services reply="ALLOW">
            <service>~/capture_goal</service>
            <service>~/start</service>
            <service>~/stop</service>
            <service>~/reset</service>
            <service>~/describe_parameters</service>
            <service>~/get_parameter_types</service>
            <service>~/get_parameters</service>
            <service>~/get_type_description</service>
            <service>~/list_parameters</service>
            <service>~/set_parameters</service>
            <service>~/set_parameters_atomically</service>
          </services>
        </profile>
      </profiles>
    </enclave>
    <enclave path="/modal_servo/sensors">
      <profiles>
        <profile ns="/" node="segmenter">
          <topics subscribe="ALLOW">
            <topic>raw_points</topic>
            <topic>parameter_events</topic>
          </topics>
          <topics publish="ALLOW">
            <topic>points</topic>
            <topic>~/status</topic>
            <topic>rosout</topic>
            <topic>parameter_events</topic>
          </topics>
          <services reply="ALLOW">
            <service>~/describe_parameters</service>
            <service>~/get_parameter_types</service>
            <service>~/get_parameters</service>
            <service>~/get_type_description</service>
            <service>~/list_parameters</service>
            <service>~/set_parameters</service>
            <service>~/set_parameters_atomically</service>
          </services>
        </profile>
      </profiles>
    </enclave>
    <enclave path="/modal_servo/operator">
      <profiles>
        <profile ns="/" node="modal_servo_operator">
          <topics subscribe="ALLOW">
            <topic>modal_servo/status</topic>
            <topic>modal_servo/servo_status</topic>
            <topic>diagnostics</topic>
          </topics>
          <topics publish="ALLOW">
            <topic>enable</topic>
            <topic>goal_points</topic>
            <topic>rosout</topic>
          </topics>
          <services request="ALLOW">
            <service>modal_servo/capture_goal</service>
            <service>modal_servo/start</service>
            <service>modal_servo/stop</service>
            <service>modal_servo/reset</service>
          </services>
          <actions call="ALLOW">
            <action>modal_servo/servo_to_shape</action>
          </actions>
        </profile>
        <profile ns="/" node="task_runner">
          <topics subscribe="ALLOW">
            <topic>goal_points</topic>
            <topic>parameter_events</topic>
          </topics>
          <topics publish="ALLOW">
            <topic>rosout</topic>
            <topic>parameter_events</topic>
          </topics>
          <services request="ALLOW">
            <service>modal_servo/stop</service>
            <service>modal_servo/capture_goal</service>
            <service>modal_servo/set_parameters_atomically</service>
            <!-- the simulated cell's regrasp and goal; a real cell's Trigger services go here -->
            <service>sim_cell/make_goal</service>
            <service>sim_cell/next_stage</service>
          </services>
          <services reply="ALLOW">
            <service>~/regrasped</service>
            <service>~/describe_parameters</service>
            <service>~/get_parameter_types</service>
            <service>~/get_parameters</service>
            <service>~/get_type_description</service>
            <service>~/list_parameters</service>
            <service>~/set_parameters</service>
            <service>~/set_parameters_atomically</service>
          </services>
          <actions call="ALLOW">
            <action>modal_servo/servo_to_shape</action>
          </actions>
          <actions execute="ALLOW">
            <action>~/run_task</action>
          </actions>
        </profile>
      </profiles>
    </enclave>
  </enclaves>
</policy>
