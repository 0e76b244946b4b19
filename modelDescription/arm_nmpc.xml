<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="arm_nmpc" guid="{db6dc134-0cca-4df9-8566-1c732d499b87}"
  description="Nonlinear MPC of a two-link arm (the paper's approaches A and B, and minimum time), SQP over a Riccati interior-point QP solver (Clarabel as its fallback and reference)"
  author="The arm_nmpc developers" version="0.1.0" copyright="Copyright (c) The arm_nmpc developers" license="MIT OR Apache-2.0"
  generationTool="arm_nmpc" variableNamingConvention="flat" numberOfEventIndicators="0">
  <CoSimulation modelIdentifier="arm_nmpc" canHandleVariableCommunicationStepSize="false" canGetAndSetFMUstate="true" canSerializeFMUstate="true" canNotUseMemoryManagementFunctions="true" providesDirectionalDerivative="false"/>
  <UnitDefinitions>
    <Unit name="N.m"><BaseUnit kg="1" m="2" s="-2"/></Unit>
    <Unit name="rad"><BaseUnit rad="1"/></Unit>
    <Unit name="rad/s"><BaseUnit s="-1" rad="1"/></Unit>
    <Unit name="m"><BaseUnit m="1"/></Unit>
    <Unit name="m/s"><BaseUnit m="1" s="-1"/></Unit>
    <Unit name="kg"><BaseUnit kg="1"/></Unit>
    <Unit name="m/s2"><BaseUnit m="1" s="-2"/></Unit>
    <Unit name="s"><BaseUnit s="1"/></Unit>
    <Unit name="1/rad2"><BaseUnit rad="-2"/></Unit>
    <Unit name="s2/rad2"><BaseUnit s="2" rad="-2"/></Unit>
    <Unit name="1"/>
    <Unit name="1/(N.m)2"><BaseUnit kg="-2" m="-4" s="4"/></Unit>
  </UnitDefinitions>
  <TypeDefinitions>
    <SimpleType name="Approach" description="formulation of the OCP">
      <Enumeration>
        <Item name="A" value="0" description="long horizon, no terminal constraint"/>
        <Item name="B" value="1" description="terminal region |x_N - x_target|^2 &lt;= epsilon"/>
        <Item name="minimum_time" value="2" description="each step the shortest horizon (up to horizon) whose terminal-region OCP is feasible; a regulator inside the region"/>
      </Enumeration>
    </SimpleType>
    <SimpleType name="Integrator" description="discretisation of the prediction model over one dt">
      <Enumeration>
        <Item name="Euler" value="0" description="forward Euler (the paper's model)"/>
        <Item name="RK4" value="1" description="one classical RK4 step"/>
      </Enumeration>
    </SimpleType>
    <SimpleType name="Convention" description="angle convention of theta2 and u">
      <Enumeration>
        <Item name="absolute" value="0" description="theta2 is the absolute angle of link 2, u the generalised forces (paper)"/>
        <Item name="relative" value="1" description="theta2 is the elbow angle, u the joint torques"/>
      </Enumeration>
    </SimpleType>
    <SimpleType name="Mode" description="how much optimisation each controller step does">
      <Enumeration>
        <Item name="SQP" value="0" description="SQP to tolerance (or a limit) every step"/>
        <Item name="RTI" value="1" description="real-time iteration: one QP per step (a cold start runs the full SQP)"/>
      </Enumeration>
    </SimpleType>
    <SimpleType name="QpSolver" description="QP solver of the SQP's subproblems">
      <Enumeration>
        <Item name="auto" value="0" description="the Riccati interior-point solver, Clarabel for the QPs it fails on or, with approach B's cone, needs more than 50 iterations for"/>
        <Item name="Clarabel" value="1" description="Clarabel alone"/>
        <Item name="Riccati" value="2" description="the Riccati interior-point solver alone"/>
      </Enumeration>
    </SimpleType>
    <SimpleType name="InputCost" description="reference u_ref of the input cost (u - u_ref)' R (u - u_ref)">
      <Enumeration>
        <Item name="steady_state" value="0" description="u_ref = the generalised forces (or joint torques, by convention) that hold the target at rest against gravity"/>
        <Item name="paper" value="1" description="u_ref = 0, the paper's u' R u"/>
      </Enumeration>
    </SimpleType>
  </TypeDefinitions>
  <LogCategories>
    <Category name="logEvents" description="initialisation and parameter changes"/>
    <Category name="logNmpcStatus" description="the OCP became infeasible, the solver failed or a fallback was applied (once per change of status)"/>
    <Category name="logSolver" description="one line per solve: status, cost, iterations, time"/>
    <Category name="logStatusWarning" description="warnings"/>
    <Category name="logStatusError" description="errors and refused calls"/>
    <Category name="logAll" description="everything"/>
  </LogCategories>
  <DefaultExperiment startTime="0.0" stopTime="30.0" stepSize="0.1"/>
  <ModelVariables>
    <ScalarVariable name="theta1" valueReference="1" causality="input" variability="continuous" description="measured theta1 (unwrapped)">
      <Real unit="rad" start="1.5707963267948966"/>
    </ScalarVariable>
    <ScalarVariable name="omega1" valueReference="2" causality="input" variability="continuous" description="measured omega1">
      <Real unit="rad/s" start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="theta2" valueReference="3" causality="input" variability="continuous" description="measured theta2 (unwrapped; absolute or elbow angle per convention)">
      <Real unit="rad" start="1.5707963267948966"/>
    </ScalarVariable>
    <ScalarVariable name="omega2" valueReference="4" causality="input" variability="continuous" description="measured omega2">
      <Real unit="rad/s" start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="u1" valueReference="10" causality="output" variability="discrete" initial="calculated" description="command for theta1, held until the next step">
      <Real unit="N.m"/>
    </ScalarVariable>
    <ScalarVariable name="u2" valueReference="11" causality="output" variability="discrete" initial="calculated" description="command for theta2, held until the next step">
      <Real unit="N.m"/>
    </ScalarVariable>
    <ScalarVariable name="status" valueReference="10" causality="output" variability="discrete" initial="calculated" description="0 solved, 1 solved inexactly or at a limit, 2 OCP infeasible (slacks active), 3 solver failure, fallback applied, 4 measurement rejected: a jump no arm within its limits can make, 5 target not reachable (the arm at rest there is within clearance_margin of or inside an obstacle, or holding it needs more than u_max; logged with the clearance or the torque): the controller drives to the nearest configuration that is clear and holdable; 5 outranks 0, 1, 2 and 4 (max_slack &gt; 0 still shows an infeasible OCP)">
      <Integer/>
    </ScalarVariable>
    <ScalarVariable name="iterations" valueReference="11" causality="output" variability="discrete" initial="calculated" description="SQP iterations of this step's solve">
      <Integer/>
    </ScalarVariable>
    <ScalarVariable name="qp_iterations" valueReference="14" causality="output" variability="discrete" initial="calculated" description="interior-point iterations of this step's solve, summed over its QPs (bounded by max_qp_iterations plus one QP's own limit)">
      <Integer/>
    </ScalarVariable>
    <ScalarVariable name="horizon_used" valueReference="12" causality="output" variability="discrete" initial="calculated" description="horizon of the OCP whose plan is applied: horizon, or the one approach 2 (minimum time) decided; 0 while approach 2's regulator holds the target or when no plan was found">
      <Integer/>
    </ScalarVariable>
    <ScalarVariable name="cost" valueReference="12" causality="output" variability="discrete" initial="calculated" description="J = sum_{k=0..N} e_k' Q e_k + sum_{k=0..N-1} (u_k - u_ref)' R (u_k - u_ref) of the current OCP at its solution (e_k = x_k - x_target, u_ref per input_cost)">
      <Real unit="1"/>
    </ScalarVariable>
    <ScalarVariable name="solve_time" valueReference="13" causality="output" variability="discrete" initial="calculated" description="wall time of this step's solve">
      <Real unit="s"/>
    </ScalarVariable>
    <ScalarVariable name="predicted_clearance" valueReference="14" causality="output" variability="discrete" initial="calculated" description="minimum clearance d - r of the plan: nodes 1..N and, with swept_clearance, the path between them; +inf without obstacles">
      <Real unit="m"/>
    </ScalarVariable>
    <ScalarVariable name="terminal_error" valueReference="15" causality="output" variability="discrete" initial="calculated" description="|x_N - x_target| of the plan, angles wrapped">
      <Real unit="1"/>
    </ScalarVariable>
    <ScalarVariable name="kkt_residual" valueReference="16" causality="output" variability="discrete" initial="calculated" description="KKT residual of the returned solution">
      <Real unit="1"/>
    </ScalarVariable>
    <ScalarVariable name="max_slack" valueReference="17" causality="output" variability="discrete" initial="calculated" description="largest constraint slack of the returned solution, in its constraint's unit (m, rad/s or state norm; &gt; 0: the OCP was infeasible)">
      <Real unit="1"/>
    </ScalarVariable>
    <ScalarVariable name="epsilon" valueReference="100" causality="parameter" variability="tunable" description="approach B terminal region: |x_N - x_target|^2 &lt;= epsilon (state components as numbers: rad, rad/s)">
      <Real unit="1" min="0.0" max="100000000.0" start="0.1"/>
    </ScalarVariable>
    <ScalarVariable name="q1" valueReference="101" causality="parameter" variability="tunable" description="state weight Q[1,1]">
      <Real unit="1/rad2" min="0.0" max="100000000.0" start="15.0"/>
    </ScalarVariable>
    <ScalarVariable name="q2" valueReference="102" causality="parameter" variability="tunable" description="state weight Q[2,2]">
      <Real unit="s2/rad2" min="0.0" max="100000000.0" start="1.0"/>
    </ScalarVariable>
    <ScalarVariable name="q3" valueReference="103" causality="parameter" variability="tunable" description="state weight Q[3,3]">
      <Real unit="1/rad2" min="0.0" max="100000000.0" start="15.0"/>
    </ScalarVariable>
    <ScalarVariable name="q4" valueReference="104" causality="parameter" variability="tunable" description="state weight Q[4,4]">
      <Real unit="s2/rad2" min="0.0" max="100000000.0" start="1.0"/>
    </ScalarVariable>
    <ScalarVariable name="r1" valueReference="105" causality="parameter" variability="tunable" description="input weight R[1,1]">
      <Real unit="1/(N.m)2" min="1e-8" max="100000000.0" start="2.0"/>
    </ScalarVariable>
    <ScalarVariable name="r2" valueReference="106" causality="parameter" variability="tunable" description="input weight R[2,2]">
      <Real unit="1/(N.m)2" min="1e-8" max="100000000.0" start="1.0"/>
    </ScalarVariable>
    <ScalarVariable name="u1_max" valueReference="107" causality="parameter" variability="tunable" description="limit |u1| &lt;= u1_max">
      <Real unit="N.m" min="0.001" max="1000000.0" start="10.0"/>
    </ScalarVariable>
    <ScalarVariable name="u2_max" valueReference="108" causality="parameter" variability="tunable" description="limit |u2| &lt;= u2_max">
      <Real unit="N.m" min="0.001" max="1000000.0" start="10.0"/>
    </ScalarVariable>
    <ScalarVariable name="omega1_max" valueReference="109" causality="parameter" variability="tunable" description="limit |omega1| &lt;= omega1_max at nodes 1..N">
      <Real unit="rad/s" min="0.001" max="10000.0" start="5.0"/>
    </ScalarVariable>
    <ScalarVariable name="omega2_max" valueReference="110" causality="parameter" variability="tunable" description="limit |omega2| &lt;= omega2_max at nodes 1..N">
      <Real unit="rad/s" min="0.001" max="10000.0" start="5.0"/>
    </ScalarVariable>
    <ScalarVariable name="dt" valueReference="111" causality="parameter" variability="fixed" description="sampling time of the OCP; fmi2DoStep must use this step">
      <Real unit="s" min="0.001" max="10.0" start="0.1"/>
    </ScalarVariable>
    <ScalarVariable name="target_theta1" valueReference="112" causality="input" variability="continuous" description="target theta1 (any representative: the controller picks the equivalent one)">
      <Real unit="rad" min="-10000.0" max="10000.0" start="-1.5707963267948966"/>
    </ScalarVariable>
    <ScalarVariable name="target_theta2" valueReference="113" causality="input" variability="continuous" description="target theta2 (any representative)">
      <Real unit="rad" min="-10000.0" max="10000.0" start="-1.5707963267948966"/>
    </ScalarVariable>
    <ScalarVariable name="L1" valueReference="114" causality="parameter" variability="fixed" description="model: length of link 1">
      <Real unit="m" min="0.001" max="1000.0" start="1.0"/>
    </ScalarVariable>
    <ScalarVariable name="L2" valueReference="115" causality="parameter" variability="fixed" description="model: length of link 2">
      <Real unit="m" min="0.001" max="1000.0" start="1.0"/>
    </ScalarVariable>
    <ScalarVariable name="M1" valueReference="116" causality="parameter" variability="fixed" description="model: point mass at the elbow">
      <Real unit="kg" min="0.001" max="1000000.0" start="1.0"/>
    </ScalarVariable>
    <ScalarVariable name="M2" valueReference="117" causality="parameter" variability="fixed" description="model: point mass at the tip">
      <Real unit="kg" min="0.001" max="1000000.0" start="1.0"/>
    </ScalarVariable>
    <ScalarVariable name="g" valueReference="118" causality="parameter" variability="fixed" description="model: gravitational acceleration">
      <Real unit="m/s2" min="0.0" max="1000.0" start="9.81"/>
    </ScalarVariable>
    <ScalarVariable name="time_limit" valueReference="119" causality="parameter" variability="tunable" description="wall-time limit of one solve (status 1 when hit); 0 = off (the default): the budget is then the iteration limits alone and the results do not depend on the machine's load, which a limit that triggers makes them do (opt in for real-time use)">
      <Real unit="s" min="0.0" max="1000000.0" start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="clearance_margin" valueReference="120" causality="parameter" variability="tunable" description="safety margin of the obstacle constraint: d - r &gt;= clearance_margin at the nodes (covers the motion between nodes; 0 is the paper's exact node constraint)">
      <Real unit="m" min="0.0" max="1000.0" start="0.01"/>
    </ScalarVariable>
    <ScalarVariable name="obstacle_x" valueReference="200" causality="input" variability="continuous" description="obstacle 1 centre x, at the last change (input: a set that changes an obstacle's position, radius or velocity re-anchors it at the current communication point; between changes its centre moves at its velocity from that anchor (values set before initialisation are the positions at the start time); the plan predicts each obstacle at constant velocity)">
      <Real unit="m" min="-1000.0" max="1000.0" start="0.75"/>
    </ScalarVariable>
    <ScalarVariable name="obstacle_y" valueReference="201" causality="input" variability="continuous" description="obstacle 1 centre y, at the last change (input: a set that changes an obstacle's position, radius or velocity re-anchors it at the current communication point; between changes its centre moves at its velocity from that anchor (values set before initialisation are the positions at the start time); the plan predicts each obstacle at constant velocity)">
      <Real unit="m" min="-1000.0" max="1000.0" start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="obstacle_r" valueReference="202" causality="input" variability="continuous" description="obstacle 1 radius (&gt; 0 when active), at the last change (input: a set that changes an obstacle's position, radius or velocity re-anchors it at the current communication point; between changes its centre moves at its velocity from that anchor (values set before initialisation are the positions at the start time); the plan predicts each obstacle at constant velocity)">
      <Real unit="m" min="0.0" max="1000.0" start="0.4"/>
    </ScalarVariable>
    <ScalarVariable name="obstacle2_x" valueReference="203" causality="input" variability="continuous" description="obstacle 2 centre x, at the last change (input: a set that changes an obstacle's position, radius or velocity re-anchors it at the current communication point; between changes its centre moves at its velocity from that anchor (values set before initialisation are the positions at the start time); the plan predicts each obstacle at constant velocity)">
      <Real unit="m" min="-1000.0" max="1000.0" start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="obstacle2_y" valueReference="204" causality="input" variability="continuous" description="obstacle 2 centre y, at the last change (input: a set that changes an obstacle's position, radius or velocity re-anchors it at the current communication point; between changes its centre moves at its velocity from that anchor (values set before initialisation are the positions at the start time); the plan predicts each obstacle at constant velocity)">
      <Real unit="m" min="-1000.0" max="1000.0" start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="obstacle2_r" valueReference="205" causality="input" variability="continuous" description="obstacle 2 radius (&gt; 0 when active), at the last change (input: a set that changes an obstacle's position, radius or velocity re-anchors it at the current communication point; between changes its centre moves at its velocity from that anchor (values set before initialisation are the positions at the start time); the plan predicts each obstacle at constant velocity)">
      <Real unit="m" min="0.0" max="1000.0" start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="obstacle3_x" valueReference="206" causality="input" variability="continuous" description="obstacle 3 centre x, at the last change (input: a set that changes an obstacle's position, radius or velocity re-anchors it at the current communication point; between changes its centre moves at its velocity from that anchor (values set before initialisation are the positions at the start time); the plan predicts each obstacle at constant velocity)">
      <Real unit="m" min="-1000.0" max="1000.0" start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="obstacle3_y" valueReference="207" causality="input" variability="continuous" description="obstacle 3 centre y, at the last change (input: a set that changes an obstacle's position, radius or velocity re-anchors it at the current communication point; between changes its centre moves at its velocity from that anchor (values set before initialisation are the positions at the start time); the plan predicts each obstacle at constant velocity)">
      <Real unit="m" min="-1000.0" max="1000.0" start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="obstacle3_r" valueReference="208" causality="input" variability="continuous" description="obstacle 3 radius (&gt; 0 when active), at the last change (input: a set that changes an obstacle's position, radius or velocity re-anchors it at the current communication point; between changes its centre moves at its velocity from that anchor (values set before initialisation are the positions at the start time); the plan predicts each obstacle at constant velocity)">
      <Real unit="m" min="0.0" max="1000.0" start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="obstacle4_x" valueReference="209" causality="input" variability="continuous" description="obstacle 4 centre x, at the last change (input: a set that changes an obstacle's position, radius or velocity re-anchors it at the current communication point; between changes its centre moves at its velocity from that anchor (values set before initialisation are the positions at the start time); the plan predicts each obstacle at constant velocity)">
      <Real unit="m" min="-1000.0" max="1000.0" start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="obstacle4_y" valueReference="210" causality="input" variability="continuous" description="obstacle 4 centre y, at the last change (input: a set that changes an obstacle's position, radius or velocity re-anchors it at the current communication point; between changes its centre moves at its velocity from that anchor (values set before initialisation are the positions at the start time); the plan predicts each obstacle at constant velocity)">
      <Real unit="m" min="-1000.0" max="1000.0" start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="obstacle4_r" valueReference="211" causality="input" variability="continuous" description="obstacle 4 radius (&gt; 0 when active), at the last change (input: a set that changes an obstacle's position, radius or velocity re-anchors it at the current communication point; between changes its centre moves at its velocity from that anchor (values set before initialisation are the positions at the start time); the plan predicts each obstacle at constant velocity)">
      <Real unit="m" min="0.0" max="1000.0" start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="obstacle5_x" valueReference="212" causality="input" variability="continuous" description="obstacle 5 centre x, at the last change (input: a set that changes an obstacle's position, radius or velocity re-anchors it at the current communication point; between changes its centre moves at its velocity from that anchor (values set before initialisation are the positions at the start time); the plan predicts each obstacle at constant velocity)">
      <Real unit="m" min="-1000.0" max="1000.0" start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="obstacle5_y" valueReference="213" causality="input" variability="continuous" description="obstacle 5 centre y, at the last change (input: a set that changes an obstacle's position, radius or velocity re-anchors it at the current communication point; between changes its centre moves at its velocity from that anchor (values set before initialisation are the positions at the start time); the plan predicts each obstacle at constant velocity)">
      <Real unit="m" min="-1000.0" max="1000.0" start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="obstacle5_r" valueReference="214" causality="input" variability="continuous" description="obstacle 5 radius (&gt; 0 when active), at the last change (input: a set that changes an obstacle's position, radius or velocity re-anchors it at the current communication point; between changes its centre moves at its velocity from that anchor (values set before initialisation are the positions at the start time); the plan predicts each obstacle at constant velocity)">
      <Real unit="m" min="0.0" max="1000.0" start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="obstacle6_x" valueReference="215" causality="input" variability="continuous" description="obstacle 6 centre x, at the last change (input: a set that changes an obstacle's position, radius or velocity re-anchors it at the current communication point; between changes its centre moves at its velocity from that anchor (values set before initialisation are the positions at the start time); the plan predicts each obstacle at constant velocity)">
      <Real unit="m" min="-1000.0" max="1000.0" start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="obstacle6_y" valueReference="216" causality="input" variability="continuous" description="obstacle 6 centre y, at the last change (input: a set that changes an obstacle's position, radius or velocity re-anchors it at the current communication point; between changes its centre moves at its velocity from that anchor (values set before initialisation are the positions at the start time); the plan predicts each obstacle at constant velocity)">
      <Real unit="m" min="-1000.0" max="1000.0" start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="obstacle6_r" valueReference="217" causality="input" variability="continuous" description="obstacle 6 radius (&gt; 0 when active), at the last change (input: a set that changes an obstacle's position, radius or velocity re-anchors it at the current communication point; between changes its centre moves at its velocity from that anchor (values set before initialisation are the positions at the start time); the plan predicts each obstacle at constant velocity)">
      <Real unit="m" min="0.0" max="1000.0" start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="obstacle7_x" valueReference="218" causality="input" variability="continuous" description="obstacle 7 centre x, at the last change (input: a set that changes an obstacle's position, radius or velocity re-anchors it at the current communication point; between changes its centre moves at its velocity from that anchor (values set before initialisation are the positions at the start time); the plan predicts each obstacle at constant velocity)">
      <Real unit="m" min="-1000.0" max="1000.0" start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="obstacle7_y" valueReference="219" causality="input" variability="continuous" description="obstacle 7 centre y, at the last change (input: a set that changes an obstacle's position, radius or velocity re-anchors it at the current communication point; between changes its centre moves at its velocity from that anchor (values set before initialisation are the positions at the start time); the plan predicts each obstacle at constant velocity)">
      <Real unit="m" min="-1000.0" max="1000.0" start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="obstacle7_r" valueReference="220" causality="input" variability="continuous" description="obstacle 7 radius (&gt; 0 when active), at the last change (input: a set that changes an obstacle's position, radius or velocity re-anchors it at the current communication point; between changes its centre moves at its velocity from that anchor (values set before initialisation are the positions at the start time); the plan predicts each obstacle at constant velocity)">
      <Real unit="m" min="0.0" max="1000.0" start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="obstacle8_x" valueReference="221" causality="input" variability="continuous" description="obstacle 8 centre x, at the last change (input: a set that changes an obstacle's position, radius or velocity re-anchors it at the current communication point; between changes its centre moves at its velocity from that anchor (values set before initialisation are the positions at the start time); the plan predicts each obstacle at constant velocity)">
      <Real unit="m" min="-1000.0" max="1000.0" start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="obstacle8_y" valueReference="222" causality="input" variability="continuous" description="obstacle 8 centre y, at the last change (input: a set that changes an obstacle's position, radius or velocity re-anchors it at the current communication point; between changes its centre moves at its velocity from that anchor (values set before initialisation are the positions at the start time); the plan predicts each obstacle at constant velocity)">
      <Real unit="m" min="-1000.0" max="1000.0" start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="obstacle8_r" valueReference="223" causality="input" variability="continuous" description="obstacle 8 radius (&gt; 0 when active), at the last change (input: a set that changes an obstacle's position, radius or velocity re-anchors it at the current communication point; between changes its centre moves at its velocity from that anchor (values set before initialisation are the positions at the start time); the plan predicts each obstacle at constant velocity)">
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
    <ScalarVariable name="approach" valueReference="1" causality="parameter" variability="fixed" description="formulation: A long horizon, B terminal region |e_N|^2 &lt;= epsilon, minimum_time the shortest feasible horizon up to horizon">
      <Enumeration declaredType="Approach" start="0"/>
    </ScalarVariable>
    <ScalarVariable name="horizon" valueReference="2" causality="parameter" variability="fixed" description="prediction horizon N (minimum_time: its upper bound)">
      <Integer min="1" max="1000" start="30"/>
    </ScalarVariable>
    <ScalarVariable name="integrator" valueReference="3" causality="parameter" variability="fixed" description="prediction model: forward Euler (paper) or RK4">
      <Enumeration declaredType="Integrator" start="1"/>
    </ScalarVariable>
    <ScalarVariable name="convention" valueReference="4" causality="parameter" variability="fixed" description="angle convention of theta2 and u">
      <Enumeration declaredType="Convention" start="0"/>
    </ScalarVariable>
    <ScalarVariable name="obstacle_count" valueReference="5" causality="parameter" variability="fixed" description="number of active obstacles, 0 to 8">
      <Integer min="0" max="8" start="1"/>
    </ScalarVariable>
    <ScalarVariable name="mode" valueReference="6" causality="parameter" variability="fixed" description="how much optimisation each step does">
      <Enumeration declaredType="Mode" start="0"/>
    </ScalarVariable>
    <ScalarVariable name="max_iterations" valueReference="7" causality="parameter" variability="tunable" description="SQP iteration limit per step (status 1 when hit)">
      <Integer min="1" max="1000000" start="30"/>
    </ScalarVariable>
    <ScalarVariable name="qp_solver" valueReference="8" causality="parameter" variability="fixed" description="QP solver of the SQP's subproblems">
      <Enumeration declaredType="QpSolver" start="0"/>
    </ScalarVariable>
    <ScalarVariable name="input_cost" valueReference="9" causality="parameter" variability="tunable" description="input cost (u - u_ref)' R (u - u_ref): u_ref the input that holds the target at rest (steady_state), or 0 (paper: the paper's u' R u, the same for the hanging target)">
      <Enumeration declaredType="InputCost" start="0"/>
    </ScalarVariable>
    <ScalarVariable name="max_qp_iterations" valueReference="13" causality="parameter" variability="tunable" description="interior-point iterations per step, summed over the SQP iterations' QPs, after which no further QP starts and the best iterate is applied (status 1, or 2 with a slack): a deterministic bound on the step's work, counted, never timed; 0 = off">
      <Integer min="0" max="1000000" start="600"/>
    </ScalarVariable>
    <ScalarVariable name="delay_compensation" valueReference="1" causality="parameter" variability="fixed" description="plan from the state predicted one step ahead with the command in flight (for Jacobi masters)">
      <Boolean start="false"/>
    </ScalarVariable>
    <ScalarVariable name="state_constraints" valueReference="2" causality="parameter" variability="fixed" description="false drops the obstacle and speed constraints (the paper's failure case 1)">
      <Boolean start="true"/>
    </ScalarVariable>
    <ScalarVariable name="swept_clearance" valueReference="3" causality="parameter" variability="fixed" description="the obstacle constraint also holds along the predicted path between the nodes (false: the paper's node-only constraint)">
      <Boolean start="true"/>
    </ScalarVariable>
    <ScalarVariable name="measurement_check" valueReference="4" causality="parameter" variability="fixed" description="reject a measurement no arm within the limits can reach in one step from the expected state (status 4) and plan from the expected state; the first step is checked against the measurement set during initialisation">
      <Boolean start="true"/>
    </ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs>
      <Unknown index="5" dependencies=""/>
      <Unknown index="6" dependencies=""/>
      <Unknown index="7" dependencies=""/>
      <Unknown index="8" dependencies=""/>
      <Unknown index="9" dependencies=""/>
      <Unknown index="10" dependencies=""/>
      <Unknown index="11" dependencies=""/>
      <Unknown index="12" dependencies=""/>
      <Unknown index="13" dependencies=""/>
      <Unknown index="14" dependencies=""/>
      <Unknown index="15" dependencies=""/>
      <Unknown index="16" dependencies=""/>
    </Outputs>
    <InitialUnknowns>
      <Unknown index="5" dependencies="1 2 3 4 17 18 19 20 21 22 23 24 25 26 27 28 29 30 31 32 33 34 35 36 37 38 39 40 41 42 43 44 45 46 47 48 49 50 51 52 53 54 55 56 57 58 59 60 61 62 63 64 65 66 67 68 69 70 71 72 73 74 75 76 77 78 79 80 81 82 83 84 85 86 87 88 89 90 91"/>
      <Unknown index="6" dependencies="1 2 3 4 17 18 19 20 21 22 23 24 25 26 27 28 29 30 31 32 33 34 35 36 37 38 39 40 41 42 43 44 45 46 47 48 49 50 51 52 53 54 55 56 57 58 59 60 61 62 63 64 65 66 67 68 69 70 71 72 73 74 75 76 77 78 79 80 81 82 83 84 85 86 87 88 89 90 91"/>
      <Unknown index="7" dependencies="1 2 3 4 17 18 19 20 21 22 23 24 25 26 27 28 29 30 31 32 33 34 35 36 37 38 39 40 41 42 43 44 45 46 47 48 49 50 51 52 53 54 55 56 57 58 59 60 61 62 63 64 65 66 67 68 69 70 71 72 73 74 75 76 77 78 79 80 81 82 83 84 85 86 87 88 89 90 91"/>
      <Unknown index="8" dependencies="1 2 3 4 17 18 19 20 21 22 23 24 25 26 27 28 29 30 31 32 33 34 35 36 37 38 39 40 41 42 43 44 45 46 47 48 49 50 51 52 53 54 55 56 57 58 59 60 61 62 63 64 65 66 67 68 69 70 71 72 73 74 75 76 77 78 79 80 81 82 83 84 85 86 87 88 89 90 91"/>
      <Unknown index="9" dependencies="1 2 3 4 17 18 19 20 21 22 23 24 25 26 27 28 29 30 31 32 33 34 35 36 37 38 39 40 41 42 43 44 45 46 47 48 49 50 51 52 53 54 55 56 57 58 59 60 61 62 63 64 65 66 67 68 69 70 71 72 73 74 75 76 77 78 79 80 81 82 83 84 85 86 87 88 89 90 91"/>
      <Unknown index="10" dependencies="1 2 3 4 17 18 19 20 21 22 23 24 25 26 27 28 29 30 31 32 33 34 35 36 37 38 39 40 41 42 43 44 45 46 47 48 49 50 51 52 53 54 55 56 57 58 59 60 61 62 63 64 65 66 67 68 69 70 71 72 73 74 75 76 77 78 79 80 81 82 83 84 85 86 87 88 89 90 91"/>
      <Unknown index="11" dependencies="1 2 3 4 17 18 19 20 21 22 23 24 25 26 27 28 29 30 31 32 33 34 35 36 37 38 39 40 41 42 43 44 45 46 47 48 49 50 51 52 53 54 55 56 57 58 59 60 61 62 63 64 65 66 67 68 69 70 71 72 73 74 75 76 77 78 79 80 81 82 83 84 85 86 87 88 89 90 91"/>
      <Unknown index="12" dependencies="1 2 3 4 17 18 19 20 21 22 23 24 25 26 27 28 29 30 31 32 33 34 35 36 37 38 39 40 41 42 43 44 45 46 47 48 49 50 51 52 53 54 55 56 57 58 59 60 61 62 63 64 65 66 67 68 69 70 71 72 73 74 75 76 77 78 79 80 81 82 83 84 85 86 87 88 89 90 91"/>
      <Unknown index="13" dependencies="1 2 3 4 17 18 19 20 21 22 23 24 25 26 27 28 29 30 31 32 33 34 35 36 37 38 39 40 41 42 43 44 45 46 47 48 49 50 51 52 53 54 55 56 57 58 59 60 61 62 63 64 65 66 67 68 69 70 71 72 73 74 75 76 77 78 79 80 81 82 83 84 85 86 87 88 89 90 91"/>
      <Unknown index="14" dependencies="1 2 3 4 17 18 19 20 21 22 23 24 25 26 27 28 29 30 31 32 33 34 35 36 37 38 39 40 41 42 43 44 45 46 47 48 49 50 51 52 53 54 55 56 57 58 59 60 61 62 63 64 65 66 67 68 69 70 71 72 73 74 75 76 77 78 79 80 81 82 83 84 85 86 87 88 89 90 91"/>
      <Unknown index="15" dependencies="1 2 3 4 17 18 19 20 21 22 23 24 25 26 27 28 29 30 31 32 33 34 35 36 37 38 39 40 41 42 43 44 45 46 47 48 49 50 51 52 53 54 55 56 57 58 59 60 61 62 63 64 65 66 67 68 69 70 71 72 73 74 75 76 77 78 79 80 81 82 83 84 85 86 87 88 89 90 91"/>
      <Unknown index="16" dependencies="1 2 3 4 17 18 19 20 21 22 23 24 25 26 27 28 29 30 31 32 33 34 35 36 37 38 39 40 41 42 43 44 45 46 47 48 49 50 51 52 53 54 55 56 57 58 59 60 61 62 63 64 65 66 67 68 69 70 71 72 73 74 75 76 77 78 79 80 81 82 83 84 85 86 87 88 89 90 91"/>
    </InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
