<?xml version='1.0' encoding='UTF-8'?>
<!-- PlotJuggler layout for a friction_drive_axis recording (namespace /axis): File > Load layout,
     then load the bag (MCAP). Curves are JointState series by name (topic/name/position). -->
<root>
 <tabbed_widget name="Main Window" parent="main_window">
  <Tab tab_name="axis" containers="1">
   <Container>
    <DockSplitter orientation="-" count="6" sizes="0.1667;0.1667;0.1667;0.1667;0.1667;0.1667">
     <DockArea name="position [m]">
      <plot style="Lines" mode="TimeSeries" flip_x="false" flip_y="false">
       <range left="0" right="1" bottom="0" top="1"/>
       <limitY/>
       <curve name="/axis/joint_states/axis/position" color="#1f77b4"/>
       <curve name="/axis/controller_state/target_m/position" color="#d62728"/>
       <curve name="/axis/controller_state/reference_m/position" color="#1ac938"/>
       <curve name="/axis/axis_driver/sim/true_state/axis/position" color="#ff7f0e"/>
      </plot>
     </DockArea>
     <DockArea name="error [m]">
      <plot style="Lines" mode="TimeSeries" flip_x="false" flip_y="false">
       <range left="0" right="1" bottom="0" top="1"/>
       <limitY/>
       <curve name="/axis/controller_state/error_m/position" color="#1f77b4"/>
      </plot>
     </DockArea>
     <DockArea name="force [N]">
      <plot style="Lines" mode="TimeSeries" flip_x="false" flip_y="false">
       <range left="0" right="1" bottom="0" top="1"/>
       <limitY/>
       <curve name="/axis/controller_state/output_n/position" color="#1f77b4"/>
       <curve name="/axis/controller_state/applied_n/position" color="#d62728"/>
       <curve name="/axis/controller_state/p_term_n/position" color="#1ac938"/>
       <curve name="/axis/controller_state/i_term_n/position" color="#ff7f0e"/>
       <curve name="/axis/controller_state/d_term_n/position" color="#9467bd"/>
       <curve name="/axis/controller_state/imc_compensation_n/position" color="#17becf"/>
      </plot>
     </DockArea>
     <DockArea name="IMC [m/s^2]">
      <plot style="Lines" mode="TimeSeries" flip_x="false" flip_y="false">
       <range left="0" right="1" bottom="0" top="1"/>
       <limitY/>
       <curve name="/axis/controller_state/imc_a_pred_m_s2/position" color="#1f77b4"/>
       <curve name="/axis/controller_state/imc_a_meas_m_s2/position" color="#d62728"/>
       <curve name="/axis/controller_state/imc_error_filtered_m_s2/position" color="#1ac938"/>
      </plot>
     </DockArea>
     <DockArea name="step results [s]">
      <plot style="Lines" mode="TimeSeries" flip_x="false" flip_y="false">
       <range left="0" right="1" bottom="0" top="1"/>
       <limitY/>
       <curve name="/axis/step_results/delay_s/position" color="#1f77b4"/>
       <curve name="/axis/step_results/t90_s/position" color="#d62728"/>
       <curve name="/axis/step_results/settling_time_s/position" color="#1ac938"/>
       <curve name="/axis/step_results/in_position_s/position" color="#ff7f0e"/>
      </plot>
     </DockArea>
     <DockArea name="step results [m]">
      <plot style="Lines" mode="TimeSeries" flip_x="false" flip_y="false">
       <range left="0" right="1" bottom="0" top="1"/>
       <limitY/>
       <curve name="/axis/step_results/size_m/position" color="#1f77b4"/>
       <curve name="/axis/step_results/shift_m/position" color="#d62728"/>
       <curve name="/axis/step_results/steady_state_error_mean_m/position" color="#1ac938"/>
       <curve name="/axis/step_results/steady_state_error_rms_m/position" color="#ff7f0e"/>
      </plot>
     </DockArea>
    </DockSplitter>
   </Container>
  </Tab>
  <currentTabIndex index="0"/>
 </tabbed_widget>
 <use_relative_time_offset enabled="1"/>
 <Plugins>
  <plugin ID="DataLoad MCAP"/>
  <plugin ID="DataLoad ROS2 bags"/>
 </Plugins>
 <previouslyLoaded_Datafiles/>
 <customMathEquations/>
 <snippets/>
</root>
