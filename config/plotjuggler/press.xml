<?xml version='1.0' encoding='UTF-8'?>
<!-- PlotJuggler layout of the press (File > Load layout), with its ROS 2 topic subscriber
     streaming the stack's topics: pressure, setpoint and reference; the actuator commands and
     states against their limits (y ranges = the limits of config/controller.yaml); the
     governor's alpha_k and flags.  JointState topics appear as /<topic>/<joint>/position. -->
<root>
 <tabbed_widget name="Main Window" parent="main_window">
  <Tab containers="1" tab_name="press">
   <Container>
    <DockSplitter orientation="-" sizes="0.3;0.25;0.25;0.2" count="4">
     <DockArea name="pressure [Pa]">
      <plot flip_x="false" style="Lines" mode="TimeSeries" flip_y="false">
       <range bottom="0" left="0" top="8000000" right="1"/>
       <limitY/>
       <curve color="#1f77b4" name="/pressure/fluid_pressure"/>
       <curve color="#d62728" name="/pressure_setpoint/fluid_pressure"/>
       <curve color="#2ca02c" name="/pressure_reference/fluid_pressure"/>
       <curve color="#9467bd" name="/governor_status/accepted_setpoint/position"/>
      </plot>
     </DockArea>
     <DockArea name="pump [rad], limits +-0.1">
      <plot flip_x="false" style="Lines" mode="TimeSeries" flip_y="false">
       <range bottom="-0.1" left="0" top="0.1" right="1"/>
       <limitY min="-0.1" max="0.1"/>
       <curve color="#1f77b4" name="/actuator_command/swashplate/position"/>
       <curve color="#ff7f0e" name="/actuator_state/swashplate/position"/>
      </plot>
     </DockArea>
     <DockArea name="valve [V], limits +-10">
      <plot flip_x="false" style="Lines" mode="TimeSeries" flip_y="false">
       <range bottom="-10" left="0" top="10" right="1"/>
       <limitY min="-10" max="10"/>
       <curve color="#1f77b4" name="/actuator_command/valve/position"/>
      </plot>
     </DockArea>
     <DockArea name="governor">
      <plot flip_x="false" style="Lines" mode="TimeSeries" flip_y="false">
       <range bottom="-0.05" left="0" top="1.05" right="1"/>
       <limitY min="-0.05" max="1.05"/>
       <curve color="#1f77b4" name="/governor_status/alpha/position"/>
       <curve color="#d62728" name="/governor_status/hold_infeasible/position"/>
       <curve color="#ff7f0e" name="/governor_status/stalled/position"/>
      </plot>
     </DockArea>
    </DockSplitter>
   </Container>
  </Tab>
  <currentTabIndex index="0"/>
 </tabbed_widget>
 <use_relative_time_offset enabled="1"/>
 <Plugins>
  <plugin ID="ROS2 Topic Subscriber">
   <use_header_stamp value="true"/>
   <discard_large_arrays value="true"/>
   <max_array_size value="100"/>
   <boolean_strings_to_number value="true"/>
   <remove_suffix_from_strings value="true"/>
   <selected_topics value="/pressure;/pressure_setpoint;/pressure_reference;/actuator_state;/actuator_command;/governor_status;/diagnostics"/>
  </plugin>
 </Plugins>
</root>
