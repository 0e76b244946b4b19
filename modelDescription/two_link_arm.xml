<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="two_link_arm" guid="{f05b4fb5-3742-410c-96a0-68c666556ca2}"
  description="Two-link planar robot arm: point masses at the link ends, Lagrangian dynamics, exact whole-body clearance to circular obstacles"
  author="The arm_nmpc developers" version="0.1.0" copyright="Copyright (c) The arm_nmpc developers" license="MIT OR Apache-2.0"
  generationTool="arm_nmpc" variableNamingConvention="flat" numberOfEventIndicators="0">
  <CoSimulation modelIdentifier="two_link_arm" canHandleVariableCommunicationStepSize="true" canGetAndSetFMUstate="true" canSerializeFMUstate="true" canNotUseMemoryManagementFunctions="true" providesDirectionalDerivative="false"/>
  <UnitDefinitions>
    <Unit name="N.m"><BaseUnit kg="1" m="2" s="-2"/></Unit>
    <Unit name="rad"><BaseUnit rad="1"/></Unit>
    <Unit name="rad/s"><BaseUnit s="-1" rad="1"/></Unit>
    <Unit name="m"><BaseUnit m="1"/></Unit>
    <Unit name="m/s"><BaseUnit m="1" s="-1"/></Unit>
    <Unit name="J"><BaseUnit kg="1" m="2" s="-2"/></Unit>
    <Unit name="kg"><BaseUnit kg="1"/></Unit>
    <Unit name="m/s2"><BaseUnit m="1" s="-2"/></Unit>
    <Unit name="N.m.s/rad"><BaseUnit kg="1" m="2" s="-1" rad="-1"/></Unit>
    <Unit name="s"><BaseUnit s="1"/></Unit>
  </UnitDefinitions>
  <TypeDefinitions>
    <SimpleType name="Convention" description="angle convention of theta2 and u">
      <Enumeration>
        <Item name="absolute" value="0" description="theta2 is the absolute angle of link 2, u the generalised forces (paper)"/>
        <Item name="relative" value="1" description="theta2 is the elbow angle, u the joint torques"/>
      </Enumeration>
    </SimpleType>
  </TypeDefinitions>
  <LogCategories>
    <Category name="logEvents" description="initialisation and parameter changes"/>
    <Category name="logStatusWarning" description="warnings"/>
    <Category name="logStatusError" description="errors and refused calls"/>
    <Category name="logAll" description="everything"/>
  </LogCategories>
  <DefaultExperiment startTime="0.0" stopTime="30.0" stepSize="0.1"/>
  <ModelVariables>
    <ScalarVariable name="u1" valueReference="1" causality="input" variability="continuous" description="generalised force on theta1, held over the step">
      <Real unit="N.m" start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="u2" valueReference="2" causality="input" variability="continuous" description="generalised force on theta2, held over the step">
      <Real unit="N.m" start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="theta1" valueReference="10" causality="output" variability="continuous" initial="calculated" description="angle of link 1 from the x axis (unwrapped)">
      <Real unit="rad"/>
    </ScalarVariable>
    <ScalarVariable name="omega1" valueReference="11" causality="output" variability="continuous" initial="calculated" description="angular rate of theta1">
      <Real unit="rad/s"/>
    </ScalarVariable>
    <ScalarVariable name="theta2" valueReference="12" causality="output" variability="continuous" initial="calculated" description="absolute angle of link 2 (convention absolute) or elbow angle (convention relative), unwrapped">
      <Real unit="rad"/>
    </ScalarVariable>
    <ScalarVariable name="omega2" valueReference="13" causality="output" variability="continuous" initial="calculated" description="angular rate of theta2">
      <Real unit="rad/s"/>
    </ScalarVariable>
    <ScalarVariable name="elbow_x" valueReference="20" causality="output" variability="continuous" initial="calculated" description="elbow position x">
      <Real unit="m"/>
    </ScalarVariable>
    <ScalarVariable name="elbow_y" valueReference="21" causality="output" variability="continuous" initial="calculated" description="elbow position y">
      <Real unit="m"/>
    </ScalarVariable>
    <ScalarVariable name="tip_x" valueReference="22" causality="output" variability="continuous" initial="calculated" description="tip position x">
      <Real unit="m"/>
    </ScalarVariable>
    <ScalarVariable name="tip_y" valueReference="23" causality="output" variability="continuous" initial="calculated" description="tip position y">
      <Real unit="m"/>
    </ScalarVariable>
    <ScalarVariable name="clearance" valueReference="24" causality="output" variability="continuous" initial="calculated" description="minimum distance of any point of either link to any obstacle minus its radius, over the last communication step (dense in time); +inf without obstacles">
      <Real unit="m"/>
    </ScalarVariable>
    <ScalarVariable name="energy" valueReference="25" causality="output" variability="continuous" initial="calculated" description="kinetic plus potential energy">
      <Real unit="J"/>
    </ScalarVariable>
    <ScalarVariable name="L1" valueReference="100" causality="parameter" variability="fixed" description="length of link 1">
      <Real unit="m" min="0.001" max="1000.0" start="1.0"/>
    </ScalarVariable>
    <ScalarVariable name="L2" valueReference="101" causality="parameter" variability="fixed" description="length of link 2">
      <Real unit="m" min="0.001" max="1000.0" start="1.0"/>
    </ScalarVariable>
    <ScalarVariable name="M1" valueReference="102" causality="parameter" variability="fixed" description="point mass at the elbow">
      <Real unit="kg" min="0.001" max="1000000.0" start="1.0"/>
    </ScalarVariable>
    <ScalarVariable name="M2" valueReference="103" causality="parameter" variability="fixed" description="point mass at the tip">
      <Real unit="kg" min="0.001" max="1000000.0" start="1.0"/>
    </ScalarVariable>
    <ScalarVariable name="g" valueReference="104" causality="parameter" variability="fixed" description="gravitational acceleration">
      <Real unit="m/s2" min="0.0" max="1000.0" start="9.81"/>
    </ScalarVariable>
    <ScalarVariable name="damping1" valueReference="105" causality="parameter" variability="fixed" description="viscous damping on theta1">
      <Real unit="N.m.s/rad" min="0.0" max="1000000.0" start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="damping2" valueReference="106" causality="parameter" variability="fixed" description="viscous damping on theta2">
      <Real unit="N.m.s/rad" min="0.0" max="1000000.0" start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="theta1_0" valueReference="110" causality="parameter" variability="fixed" description="initial theta1">
      <Real unit="rad" min="-1000000.0" max="1000000.0" start="1.5707963267948966"/>
    </ScalarVariable>
    <ScalarVariable name="omega1_0" valueReference="111" causality="parameter" variability="fixed" description="initial omega1">
      <Real unit="rad/s" min="-1000.0" max="1000.0" start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="theta2_0" valueReference="112" causality="parameter" variability="fixed" description="initial theta2">
      <Real unit="rad" min="-1000000.0" max="1000000.0" start="1.5707963267948966"/>
    </ScalarVariable>
    <ScalarVariable name="omega2_0" valueReference="113" causality="parameter" variability="fixed" description="initial omega2">
      <Real unit="rad/s" min="-1000.0" max="1000.0" start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="max_substep" valueReference="114" causality="parameter" variability="fixed" description="largest internal RK4 substep">
      <Real unit="s" min="1e-6" max="1.0" start="0.0005"/>
    </ScalarVariable>
    <ScalarVariable name="u1_saturation" valueReference="115" causality="parameter" variability="fixed" description="actuator saturation: the plant clips |u1| to this">
      <Real unit="N.m" min="0.0" max="1000000.0" start="1000000.0"/>
    </ScalarVariable>
    <ScalarVariable name="u2_saturation" valueReference="116" causality="parameter" variability="fixed" description="actuator saturation: the plant clips |u2| to this">
      <Real unit="N.m" min="0.0" max="1000000.0" start="1000000.0"/>
    </ScalarVariable>
    <ScalarVariable name="obstacle_x" valueReference="200" causality="input" variability="continuous" description="obstacle 1 centre x, at the last change (input: a set that changes an obstacle's position, radius or velocity re-anchors it at the current communication point; between changes its centre moves at its velocity from that anchor (values set before initialisation are the positions at the start time))">
      <Real unit="m" min="-1000.0" max="1000.0" start="0.75"/>
    </ScalarVariable>
    <ScalarVariable name="obstacle_y" valueReference="201" causality="input" variability="continuous" description="obstacle 1 centre y, at the last change (input: a set that changes an obstacle's position, radius or velocity re-anchors it at the current communication point; between changes its centre moves at its velocity from that anchor (values set before initialisation are the positions at the start time))">
      <Real unit="m" min="-1000.0" max="1000.0" start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="obstacle_r" valueReference="202" causality="input" variability="continuous" description="obstacle 1 radius (&gt; 0 when active), at the last change (input: a set that changes an obstacle's position, radius or velocity re-anchors it at the current communication point; between changes its centre moves at its velocity from that anchor (values set before initialisation are the positions at the start time))">
      <Real unit="m" min="0.0" max="1000.0" start="0.4"/>
    </ScalarVariable>
    <ScalarVariable name="obstacle2_x" valueReference="203" causality="input" variability="continuous" description="obstacle 2 centre x, at the last change (input: a set that changes an obstacle's position, radius or velocity re-anchors it at the current communication point; between changes its centre moves at its velocity from that anchor (values set before initialisation are the positions at the start time))">
      <Real unit="m" min="-1000.0" max="1000.0" start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="obstacle2_y" valueReference="204" causality="input" variability="continuous" description="obstacle 2 centre y, at the last change (input: a set that changes an obstacle's position, radius or velocity re-anchors it at the current communication point; between changes its centre moves at its velocity from that anchor (values set before initialisation are the positions at the start time))">
      <Real unit="m" min="-1000.0" max="1000.0" start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="obstacle2_r" valueReference="205" causality="input" variability="continuous" description="obstacle 2 radius (&gt; 0 when active), at the last change (input: a set that changes an obstacle's position, radius or velocity re-anchors it at the current communication point; between changes its centre moves at its velocity from that anchor (values set before initialisation are the positions at the start time))">
      <Real unit="m" min="0.0" max="1000.0" start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="obstacle3_x" valueReference="206" causality="input" variability="continuous" description="obstacle 3 centre x, at the last change (input: a set that changes an obstacle's position, radius or velocity re-anchors it at the current communication point; between changes its centre moves at its velocity from that anchor (values set before initialisation are the positions at the start time))">
      <Real unit="m" min="-1000.0" max="1000.0" start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="obstacle3_y" valueReference="207" causality="input" variability="continuous" description="obstacle 3 centre y, at the last change (input: a set that changes an obstacle's position, radius or velocity re-anchors it at the current communication point; between changes its centre moves at its velocity from that anchor (values set before initialisation are the positions at the start time))">
      <Real unit="m" min="-1000.0" max="1000.0" start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="obstacle3_r" valueReference="208" causality="input" variability="continuous" description="obstacle 3 radius (&gt; 0 when active), at the last change (input: a set that changes an obstacle's position, radius or velocity re-anchors it at the current communication point; between changes its centre moves at its velocity from that anchor (values set before initialisation are the positions at the start time))">
      <Real unit="m" min="0.0" max="1000.0" start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="obstacle4_x" valueReference="209" causality="input" variability="continuous" description="obstacle 4 centre x, at the last change (input: a set that changes an obstacle's position, radius or velocity re-anchors it at the current communication point; between changes its centre moves at its velocity from that anchor (values set before initialisation are the positions at the start time))">
      <Real unit="m" min="-1000.0" max="1000.0" start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="obstacle4_y" valueReference="210" causality="input" variability="continuous" description="obstacle 4 centre y, at the last change (input: a set that changes an obstacle's position, radius or velocity re-anchors it at the current communication point; between changes its centre moves at its velocity from that anchor (values set before initialisation are the positions at the start time))">
      <Real unit="m" min="-1000.0" max="1000.0" start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="obstacle4_r" valueReference="211" causality="input" variability="continuous" description="obstacle 4 radius (&gt; 0 when active), at the last change (input: a set that changes an obstacle's position, radius or velocity re-anchors it at the current communication point; between changes its centre moves at its velocity from that anchor (values set before initialisation are the positions at the start time))">
      <Real unit="m" min="0.0" max="1000.0" start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="obstacle5_x" valueReference="212" causality="input" variability="continuous" description="obstacle 5 centre x, at the last change (input: a set that changes an obstacle's position, radius or velocity re-anchors it at the current communication point; between changes its centre moves at its velocity from that anchor (values set before initialisation are the positions at the start time))">
      <Real unit="m" min="-1000.0" max="1000.0" start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="obstacle5_y" valueReference="213" causality="input" variability="continuous" description="obstacle 5 centre y, at the last change (input: a set that changes an obstacle's position, radius or velocity re-anchors it at the current communication point; between changes its centre moves at its velocity from that anchor (values set before initialisation are the positions at the start time))">
      <Real unit="m" min="-1000.0" max="1000.0" start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="obstacle5_r" valueReference="214" causality="input" variability="continuous" description="obstacle 5 radius (&gt; 0 when active), at the last change (input: a set that changes an obstacle's position, radius or velocity re-anchors it at the current communication point; between changes its centre moves at its velocity from that anchor (values set before initialisation are the positions at the start time))">
      <Real unit="m" min="0.0" max="1000.0" start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="obstacle6_x" valueReference="215" causality="input" variability="continuous" description="obstacle 6 centre x, at the last change (input: a set that changes an obstacle's position, radius or velocity re-anchors it at the current communication point; between changes its centre moves at its velocity from that anchor (values set before initialisation are the positions at the start time))">
      <Real unit="m" min="-1000.0" max="1000.0" start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="obstacle6_y" valueReference="216" causality="input" variability="continuous" description="obstacle 6 centre y, at the last change (input: a set that changes an obstacle's position, radius or velocity re-anchors it at the current communication point; between changes its centre moves at its velocity from that anchor (values set before initialisation are the positions at the start time))">
      <Real unit="m" min="-1000.0" max="1000.0" start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="obstacle6_r" valueReference="217" causality="input" variability="continuous" description="obstacle 6 radius (&gt; 0 when active), at the last change (input: a set that changes an obstacle's position, radius or velocity re-anchors it at the current communication point; between changes its centre moves at its velocity from that anchor (values set before initialisation are the positions at the start time))">
      <Real unit="m" min="0.0" max="1000.0" start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="obstacle7_x" valueReference="218" causality="input" variability="continuous" description="obstacle 7 centre x, at the last change (input: a set that changes an obstacle's position, radius or velocity re-anchors it at the current communication point; between changes its centre moves at its velocity from that anchor (values set before initialisation are the positions at the start time))">
      <Real unit="m" min="-1000.0" max="1000.0" start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="obstacle7_y" valueReference="219" causality="input" variability="continuous" description="obstacle 7 centre y, at the last change (input: a set that changes an obstacle's position, radius or velocity re-anchors it at the current communication point; between changes its centre moves at its velocity from that anchor (values set before initialisation are the positions at the start time))">
      <Real unit="m" min="-1000.0" max="1000.0" start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="obstacle7_r" valueReference="220" causality="input" variability="continuous" description="obstacle 7 radius (&gt; 0 when active), at the last change (input: a set that changes an obstacle's position, radius or velocity re-anchors it at the current communication point; between changes its centre moves at its velocity from that anchor (values set before initialisation are the positions at the start time))">
      <Real unit="m" min="0.0" max="1000.0" start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="obstacle8_x" valueReference="221" causality="input" variability="continuous" description="obstacle 8 centre x, at the last change (input: a set that changes an obstacle's position, radius or velocity re-anchors it at the current communication point; between changes its centre moves at its velocity from that anchor (values set before initialisation are the positions at the start time))">
      <Real unit="m" min="-1000.0" max="1000.0" start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="obstacle8_y" valueReference="222" causality="input" variability="continuous" description="obstacle 8 centre y, at the last change (input: a set that changes an obstacle's position, radius or velocity re-anchors it at the current communication point; between changes its centre moves at its velocity from that anchor (values set before initialisation are the positions at the start time))">
      <Real unit="m" min="-1000.0" max="1000.0" start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="obstacle8_r" valueReference="223" causality="input" variability="continuous" description="obstacle 8 radius (&gt; 0 when active), at the last change (input: a set that changes an obstacle's position, radius or velocity re-anchors it at the current communication point; between changes its centre moves at its velocity from that anchor (values set before initialisation are the positions at the start time))">
      <Real unit="m" min="0.0" max="1000.0" start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="obstacle_vx" valueReference="230" causality="input" variability="continuous" description="obstacle 1 velocity x: the centre moves at it from where it was at the last change of an obstacle input">
      <Real unit="m/s" min="-1000.0" max="1000.0" start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="obstacle_vy" valueReference="231" causality="input" variability="continuous" description="obstacle 1 velocity y: the centre moves at it from where it was at the last change of an obstacle input">
      <Real unit="m/s" min="-1000.0" max="1000.0" start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="obstacle2_vx" valueReference="232" causality="input" variability="continuous" description="obstacle 2 velocity x: the centre moves at it from where it was at the last change of an obstacle input">
      <Real unit="m/s" min="-1000.0" max="1000.0" start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="obstacle2_vy" valueReference="233" causality="input" variability="continuous" description="obstacle 2 velocity y: the centre moves at it from where it was at the last change of an obstacle input">
      <Real unit="m/s" min="-1000.0" max="1000.0" start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="obstacle3_vx" valueReference="234" causality="input" variability="continuous" description="obstacle 3 velocity x: the centre moves at it from where it was at the last change of an obstacle input">
      <Real unit="m/s" min="-1000.0" max="1000.0" start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="obstacle3_vy" valueReference="235" causality="input" variability="continuous" description="obstacle 3 velocity y: the centre moves at it from where it was at the last change of an obstacle input">
      <Real unit="m/s" min="-1000.0" max="1000.0" start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="obstacle4_vx" valueReference="236" causality="input" variability="continuous" description="obstacle 4 velocity x: the centre moves at it from where it was at the last change of an obstacle input">
      <Real unit="m/s" min="-1000.0" max="1000.0" start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="obstacle4_vy" valueReference="237" causality="input" variability="continuous" description="obstacle 4 velocity y: the centre moves at it from where it was at the last change of an obstacle input">
      <Real unit="m/s" min="-1000.0" max="1000.0" start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="obstacle5_vx" valueReference="238" causality="input" variability="continuous" description="obstacle 5 velocity x: the centre moves at it from where it was at the last change of an obstacle input">
      <Real unit="m/s" min="-1000.0" max="1000.0" start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="obstacle5_vy" valueReference="239" causality="input" variability="continuous" description="obstacle 5 velocity y: the centre moves at it from where it was at the last change of an obstacle input">
      <Real unit="m/s" min="-1000.0" max="1000.0" start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="obstacle6_vx" valueReference="240" causality="input" variability="continuous" description="obstacle 6 velocity x: the centre moves at it from where it was at the last change of an obstacle input">
      <Real unit="m/s" min="-1000.0" max="1000.0" start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="obstacle6_vy" valueReference="241" causality="input" variability="continuous" description="obstacle 6 velocity y: the centre moves at it from where it was at the last change of an obstacle input">
      <Real unit="m/s" min="-1000.0" max="1000.0" start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="obstacle7_vx" valueReference="242" causality="input" variability="continuous" description="obstacle 7 velocity x: the centre moves at it from where it was at the last change of an obstacle input">
      <Real unit="m/s" min="-1000.0" max="1000.0" start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="obstacle7_vy" valueReference="243" causality="input" variability="continuous" description="obstacle 7 velocity y: the centre moves at it from where it was at the last change of an obstacle input">
      <Real unit="m/s" min="-1000.0" max="1000.0" start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="obstacle8_vx" valueReference="244" causality="input" variability="continuous" description="obstacle 8 velocity x: the centre moves at it from where it was at the last change of an obstacle input">
      <Real unit="m/s" min="-1000.0" max="1000.0" start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="obstacle8_vy" valueReference="245" causality="input" variability="continuous" description="obstacle 8 velocity y: the centre moves at it from where it was at the last change of an obstacle input">
      <Real unit="m/s" min="-1000.0" max="1000.0" start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="obstacle_x_now" valueReference="250" causality="output" variability="continuous" initial="calculated" description="obstacle 1 centre x at the current communication point, where its velocity has moved it">
      <Real unit="m"/>
    </ScalarVariable>
    <ScalarVariable name="obstacle_y_now" valueReference="251" causality="output" variability="continuous" initial="calculated" description="obstacle 1 centre y at the current communication point, where its velocity has moved it">
      <Real unit="m"/>
    </ScalarVariable>
    <ScalarVariable name="obstacle2_x_now" valueReference="252" causality="output" variability="continuous" initial="calculated" description="obstacle 2 centre x at the current communication point, where its velocity has moved it">
      <Real unit="m"/>
    </ScalarVariable>
    <ScalarVariable name="obstacle2_y_now" valueReference="253" causality="output" variability="continuous" initial="calculated" description="obstacle 2 centre y at the current communication point, where its velocity has moved it">
      <Real unit="m"/>
    </ScalarVariable>
    <ScalarVariable name="obstacle3_x_now" valueReference="254" causality="output" variability="continuous" initial="calculated" description="obstacle 3 centre x at the current communication point, where its velocity has moved it">
      <Real unit="m"/>
    </ScalarVariable>
    <ScalarVariable name="obstacle3_y_now" valueReference="255" causality="output" variability="continuous" initial="calculated" description="obstacle 3 centre y at the current communication point, where its velocity has moved it">
      <Real unit="m"/>
    </ScalarVariable>
    <ScalarVariable name="obstacle4_x_now" valueReference="256" causality="output" variability="continuous" initial="calculated" description="obstacle 4 centre x at the current communication point, where its velocity has moved it">
      <Real unit="m"/>
    </ScalarVariable>
    <ScalarVariable name="obstacle4_y_now" valueReference="257" causality="output" variability="continuous" initial="calculated" description="obstacle 4 centre y at the current communication point, where its velocity has moved it">
      <Real unit="m"/>
    </ScalarVariable>
    <ScalarVariable name="obstacle5_x_now" valueReference="258" causality="output" variability="continuous" initial="calculated" description="obstacle 5 centre x at the current communication point, where its velocity has moved it">
      <Real unit="m"/>
    </ScalarVariable>
    <ScalarVariable name="obstacle5_y_now" valueReference="259" causality="output" variability="continuous" initial="calculated" description="obstacle 5 centre y at the current communication point, where its velocity has moved it">
      <Real unit="m"/>
    </ScalarVariable>
    <ScalarVariable name="obstacle6_x_now" valueReference="260" causality="output" variability="continuous" initial="calculated" description="obstacle 6 centre x at the current communication point, where its velocity has moved it">
      <Real unit="m"/>
    </ScalarVariable>
    <ScalarVariable name="obstacle6_y_now" valueReference="261" causality="output" variability="continuous" initial="calculated" description="obstacle 6 centre y at the current communication point, where its velocity has moved it">
      <Real unit="m"/>
    </ScalarVariable>
    <ScalarVariable name="obstacle7_x_now" valueReference="262" causality="output" variability="continuous" initial="calculated" description="obstacle 7 centre x at the current communication point, where its velocity has moved it">
      <Real unit="m"/>
    </ScalarVariable>
    <ScalarVariable name="obstacle7_y_now" valueReference="263" causality="output" variability="continuous" initial="calculated" description="obstacle 7 centre y at the current communication point, where its velocity has moved it">
      <Real unit="m"/>
    </ScalarVariable>
    <ScalarVariable name="obstacle8_x_now" valueReference="264" causality="output" variability="continuous" initial="calculated" description="obstacle 8 centre x at the current communication point, where its velocity has moved it">
      <Real unit="m"/>
    </ScalarVariable>
    <ScalarVariable name="obstacle8_y_now" valueReference="265" causality="output" variability="continuous" initial="calculated" description="obstacle 8 centre y at the current communication point, where its velocity has moved it">
      <Real unit="m"/>
    </ScalarVariable>
    <ScalarVariable name="convention" valueReference="1" causality="parameter" variability="fixed" description="angle convention of theta2 and u">
      <Enumeration declaredType="Convention" start="0"/>
    </ScalarVariable>
    <ScalarVariable name="obstacle_count" valueReference="2" causality="parameter" variability="fixed" description="number of active obstacles, 0 to 8">
      <Integer min="0" max="8" start="1"/>
    </ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs>
      <Unknown index="3" dependencies=""/>
      <Unknown index="4" dependencies=""/>
      <Unknown index="5" dependencies=""/>
      <Unknown index="6" dependencies=""/>
      <Unknown index="7" dependencies=""/>
      <Unknown index="8" dependencies=""/>
      <Unknown index="9" dependencies=""/>
      <Unknown index="10" dependencies=""/>
      <Unknown index="11" dependencies=""/>
      <Unknown index="12" dependencies=""/>
      <Unknown index="67" dependencies=""/>
      <Unknown index="68" dependencies=""/>
      <Unknown index="69" dependencies=""/>
      <Unknown index="70" dependencies=""/>
      <Unknown index="71" dependencies=""/>
      <Unknown index="72" dependencies=""/>
      <Unknown index="73" dependencies=""/>
      <Unknown index="74" dependencies=""/>
      <Unknown index="75" dependencies=""/>
      <Unknown index="76" dependencies=""/>
      <Unknown index="77" dependencies=""/>
      <Unknown index="78" dependencies=""/>
      <Unknown index="79" dependencies=""/>
      <Unknown index="80" dependencies=""/>
      <Unknown index="81" dependencies=""/>
      <Unknown index="82" dependencies=""/>
    </Outputs>
    <InitialUnknowns>
      <Unknown index="3" dependencies="20"/>
      <Unknown index="4" dependencies="21"/>
      <Unknown index="5" dependencies="22"/>
      <Unknown index="6" dependencies="23"/>
      <Unknown index="7" dependencies="13 20"/>
      <Unknown index="8" dependencies="13 20"/>
      <Unknown index="9" dependencies="13 14 20 22 83"/>
      <Unknown index="10" dependencies="13 14 20 22 83"/>
      <Unknown index="11" dependencies="13 14 20 22 27 28 29 30 31 32 33 34 35 36 37 38 39 40 41 42 43 44 45 46 47 48 49 50 83 84"/>
      <Unknown index="12" dependencies="13 14 15 16 17 20 21 22 23 83"/>
      <Unknown index="67" dependencies="27"/>
      <Unknown index="68" dependencies="28"/>
      <Unknown index="69" dependencies="30"/>
      <Unknown index="70" dependencies="31"/>
      <Unknown index="71" dependencies="33"/>
      <Unknown index="72" dependencies="34"/>
      <Unknown index="73" dependencies="36"/>
      <Unknown index="74" dependencies="37"/>
      <Unknown index="75" dependencies="39"/>
      <Unknown index="76" dependencies="40"/>
      <Unknown index="77" dependencies="42"/>
      <Unknown index="78" dependencies="43"/>
      <Unknown index="79" dependencies="45"/>
      <Unknown index="80" dependencies="46"/>
      <Unknown index="81" dependencies="48"/>
      <Unknown index="82" dependencies="49"/>
    </InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
