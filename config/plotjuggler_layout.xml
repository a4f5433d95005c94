<?xml version='1.0' encoding='UTF-8'?>
<root>
 <tabbed_widget parent="main_window" name="Main Window">
 <Tab tab_name="paper plots" containers="1">
  <Container>
   <DockSplitter orientation="-" count="7" sizes="0.1429;0.1429;0.1429;0.1429;0.1429;0.1429;0.1429">
    <DockArea name="tracking: r and y">
     <plot mode="TimeSeries" style="Lines" flip_x="false" flip_y="false">
      <curve name="/axis/reference/data[2]" color="#1f77b4"/>
      <curve name="/axis/state/data[2]" color="#d62728"/>
     </plot>
    </DockArea>
    <DockArea name="z1 with +-Phi1">
     <plot mode="TimeSeries" style="Lines" flip_x="false" flip_y="false">
      <curve name="/axis/controller_diagnostics/data[4]" color="#1f77b4"/>
      <curve name="/axis/controller_diagnostics/data[10]" color="#d62728"/>
     </plot>
    </DockArea>
    <DockArea name="z2 with +-Phi2">
     <plot mode="TimeSeries" style="Lines" flip_x="false" flip_y="false">
      <curve name="/axis/controller_diagnostics/data[5]" color="#1f77b4"/>
      <curve name="/axis/controller_diagnostics/data[11]" color="#d62728"/>
     </plot>
    </DockArea>
    <DockArea name="z3 with +-Phi3">
     <plot mode="TimeSeries" style="Lines" flip_x="false" flip_y="false">
      <curve name="/axis/controller_diagnostics/data[6]" color="#1f77b4"/>
      <curve name="/axis/controller_diagnostics/data[12]" color="#d62728"/>
     </plot>
    </DockArea>
    <DockArea name="control input u">
     <plot mode="TimeSeries" style="Lines" flip_x="false" flip_y="false">
      <curve name="/axis/controller_diagnostics/data[2]" color="#1f77b4"/>
     </plot>
    </DockArea>
    <DockArea name="estimates theta1..6">
     <plot mode="TimeSeries" style="Lines" flip_x="false" flip_y="false">
      <curve name="/axis/controller_diagnostics/data[13]" color="#1f77b4"/>
      <curve name="/axis/controller_diagnostics/data[14]" color="#d62728"/>
      <curve name="/axis/controller_diagnostics/data[15]" color="#2ca02c"/>
      <curve name="/axis/controller_diagnostics/data[16]" color="#ff7f0e"/>
      <curve name="/axis/controller_diagnostics/data[17]" color="#9467bd"/>
      <curve name="/axis/controller_diagnostics/data[18]" color="#8c564b"/>
     </plot>
    </DockArea>
    <DockArea name="pressures P1, P2">
     <plot mode="TimeSeries" style="Lines" flip_x="false" flip_y="false">
      <curve name="/axis/state/data[4]" color="#1f77b4"/>
      <curve name="/axis/state/data[5]" color="#d62728"/>
     </plot>
    </DockArea>
   </DockSplitter>
  </Container>
 </Tab>
 <currentTabIndex index="0"/>
 </tabbed_widget>
 <use_relative_time_offset enabled="0"/>
</root>
