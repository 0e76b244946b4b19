<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="arm_nmpc" guid="{db6dc134-0cca-4df9-8566-1c732d499b87}"
  description="Nonlinear MPC of a two-link arm (paper approaches A and B), SQP over a Riccati interior-point QP solver (Clarabel as its fallback and reference)"
  generationTool="arm_nmpc" version="0.1.0" variableNamingConvention="flat" numberOfEventIndicators="0">
  <CoSimulation modelIdentifier="arm_nmpc" canHandleVariableCommunicationStepSize="false" canGetAndSetFMUstate="true" canSerializeFMUstate="true" canNotUseMemoryManagementFunctions="true" providesDirectionalDerivative="false"/>
  <UnitDefinitions>
    <Unit name="N.m"><BaseUnit kg="1" m="2" s="-2"/></Unit>
    <Unit name="rad"><BaseUnit rad="1"/></Unit>
    <Unit name="rad/s"><BaseUnit s="-1" rad="1"/></Unit>
    <Unit name="m"><BaseUnit m="1"/></Unit>
    <Unit name="kg"><BaseUnit kg="1"/></Unit>
    <Unit name="m/s2"><BaseUnit m="1" s="-2"/></Unit>
    <Unit name="s"><BaseUnit s="1"/></Unit>
    <Unit name="1/rad2"><BaseUnit rad="-2"/></Unit>
    <Unit name="1/(N.m)2"><BaseUnit kg="-2" m="-4" s="4"/></Unit>
  </UnitDefinitions>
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
    <ScalarVariable name="status" valueReference="10" causality="output" variability="discrete" initial="calculated" description="0 solved, 1 solved inexactly or at a limit, 2 OCP infeasible (slacks active), 3 solver failure, fallback applied">
      <Integer/>
    </ScalarVariable>
    <ScalarVariable name="iterations" valueReference="11" causality="output" variability="discrete" initial="calculated" description="SQP iterations of this step's solve">
      <Integer/>
    </ScalarVariable>
    <ScalarVariable name="cost" valueReference="12" causality="output" variability="discrete" initial="calculated" description="J of the current OCP at its solution (DESIGN.md section 4 sums)">
      <Real/>
    </ScalarVariable>
    <ScalarVariable name="solve_time" valueReference="13" causality="output" variability="discrete" initial="calculated" description="wall time of this step's solve">
      <Real unit="s"/>
    </ScalarVariable>
    <ScalarVariable name="predicted_clearance" valueReference="14" causality="output" variability="discrete" initial="calculated" description="minimum clearance d - r of the plan: nodes 1..N and, with swept_clearance, the path between them; +inf without obstacles">
      <Real unit="m"/>
    </ScalarVariable>
    <ScalarVariable name="terminal_error" valueReference="15" causality="output" variability="discrete" initial="calculated" description="|x_N - x_target| of the plan, angles wrapped">
      <Real/>
    </ScalarVariable>
    <ScalarVariable name="kkt_residual" valueReference="16" causality="output" variability="discrete" initial="calculated" description="KKT residual of the returned solution">
      <Real/>
    </ScalarVariable>
    <ScalarVariable name="max_slack" valueReference="17" causality="output" variability="discrete" initial="calculated" description="largest constraint slack of the returned solution (&gt; 0: the OCP was infeasible)">
      <Real/>
    </ScalarVariable>
    <ScalarVariable name="epsilon" valueReference="100" causality="parameter" variability="tunable" description="approach B terminal region: |x_N - x_target|^2 &lt;= epsilon">
      <Real start="0.1"/>
    </ScalarVariable>
    <ScalarVariable name="q1" valueReference="101" causality="parameter" variability="tunable" description="state weight Q[1,1]">
      <Real unit="1/rad2" start="1.0"/>
    </ScalarVariable>
    <ScalarVariable name="q2" valueReference="102" causality="parameter" variability="tunable" description="state weight Q[2,2]">
      <Real start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="q3" valueReference="103" causality="parameter" variability="tunable" description="state weight Q[3,3]">
      <Real unit="1/rad2" start="1.0"/>
    </ScalarVariable>
    <ScalarVariable name="q4" valueReference="104" causality="parameter" variability="tunable" description="state weight Q[4,4]">
      <Real start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="r1" valueReference="105" causality="parameter" variability="tunable" description="input weight R[1,1]">
      <Real unit="1/(N.m)2" start="2.0"/>
    </ScalarVariable>
    <ScalarVariable name="r2" valueReference="106" causality="parameter" variability="tunable" description="input weight R[2,2]">
      <Real unit="1/(N.m)2" start="1.0"/>
    </ScalarVariable>
    <ScalarVariable name="u1_max" valueReference="107" causality="parameter" variability="tunable" description="limit |u1| &lt;= u1_max">
      <Real unit="N.m" start="10.0"/>
    </ScalarVariable>
    <ScalarVariable name="u2_max" valueReference="108" causality="parameter" variability="tunable" description="limit |u2| &lt;= u2_max">
      <Real unit="N.m" start="10.0"/>
    </ScalarVariable>
    <ScalarVariable name="omega1_max" valueReference="109" causality="parameter" variability="tunable" description="limit |omega1| &lt;= omega1_max at nodes 1..N">
      <Real unit="rad/s" start="5.0"/>
    </ScalarVariable>
    <ScalarVariable name="omega2_max" valueReference="110" causality="parameter" variability="tunable" description="limit |omega2| &lt;= omega2_max at nodes 1..N">
      <Real unit="rad/s" start="5.0"/>
    </ScalarVariable>
    <ScalarVariable name="dt" valueReference="111" causality="parameter" variability="fixed" description="sampling time of the OCP; fmi2DoStep must use this step">
      <Real unit="s" start="0.1"/>
    </ScalarVariable>
    <ScalarVariable name="target_theta1" valueReference="112" causality="parameter" variability="tunable" description="target theta1 (any representative: the controller picks the equivalent one)">
      <Real unit="rad" start="-1.5707963267948966"/>
    </ScalarVariable>
    <ScalarVariable name="target_theta2" valueReference="113" causality="parameter" variability="tunable" description="target theta2 (any representative)">
      <Real unit="rad" start="-1.5707963267948966"/>
    </ScalarVariable>
    <ScalarVariable name="L1" valueReference="114" causality="parameter" variability="fixed" description="model: length of link 1">
      <Real unit="m" start="1.0"/>
    </ScalarVariable>
    <ScalarVariable name="L2" valueReference="115" causality="parameter" variability="fixed" description="model: length of link 2">
      <Real unit="m" start="1.0"/>
    </ScalarVariable>
    <ScalarVariable name="M1" valueReference="116" causality="parameter" variability="fixed" description="model: point mass at the elbow">
      <Real unit="kg" start="1.0"/>
    </ScalarVariable>
    <ScalarVariable name="M2" valueReference="117" causality="parameter" variability="fixed" description="model: point mass at the tip">
      <Real unit="kg" start="1.0"/>
    </ScalarVariable>
    <ScalarVariable name="g" valueReference="118" causality="parameter" variability="fixed" description="model: gravitational acceleration">
      <Real unit="m/s2" start="9.81"/>
    </ScalarVariable>
    <ScalarVariable name="time_limit" valueReference="119" causality="parameter" variability="tunable" description="wall-time limit of one solve (status 1 when hit)">
      <Real unit="s" start="1.0"/>
    </ScalarVariable>
    <ScalarVariable name="clearance_margin" valueReference="120" causality="parameter" variability="tunable" description="safety margin of the obstacle constraint: d - r &gt;= clearance_margin at the nodes (covers the motion between nodes; 0 is the paper's exact node constraint)">
      <Real unit="m" start="0.01"/>
    </ScalarVariable>
    <ScalarVariable name="obstacle_x" valueReference="200" causality="parameter" variability="tunable" description="obstacle 1 centre x">
      <Real unit="m" start="0.75"/>
    </ScalarVariable>
    <ScalarVariable name="obstacle_y" valueReference="201" causality="parameter" variability="tunable" description="obstacle 1 centre y">
      <Real unit="m" start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="obstacle_r" valueReference="202" causality="parameter" variability="tunable" description="obstacle 1 radius (&gt; 0 when active)">
      <Real unit="m" start="0.4"/>
    </ScalarVariable>
    <ScalarVariable name="obstacle2_x" valueReference="203" causality="parameter" variability="tunable" description="obstacle 2 centre x">
      <Real unit="m" start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="obstacle2_y" valueReference="204" causality="parameter" variability="tunable" description="obstacle 2 centre y">
      <Real unit="m" start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="obstacle2_r" valueReference="205" causality="parameter" variability="tunable" description="obstacle 2 radius (&gt; 0 when active)">
      <Real unit="m" start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="obstacle3_x" valueReference="206" causality="parameter" variability="tunable" description="obstacle 3 centre x">
      <Real unit="m" start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="obstacle3_y" valueReference="207" causality="parameter" variability="tunable" description="obstacle 3 centre y">
      <Real unit="m" start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="obstacle3_r" valueReference="208" causality="parameter" variability="tunable" description="obstacle 3 radius (&gt; 0 when active)">
      <Real unit="m" start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="obstacle4_x" valueReference="209" causality="parameter" variability="tunable" description="obstacle 4 centre x">
      <Real unit="m" start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="obstacle4_y" valueReference="210" causality="parameter" variability="tunable" description="obstacle 4 centre y">
      <Real unit="m" start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="obstacle4_r" valueReference="211" causality="parameter" variability="tunable" description="obstacle 4 radius (&gt; 0 when active)">
      <Real unit="m" start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="obstacle5_x" valueReference="212" causality="parameter" variability="tunable" description="obstacle 5 centre x">
      <Real unit="m" start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="obstacle5_y" valueReference="213" causality="parameter" variability="tunable" description="obstacle 5 centre y">
      <Real unit="m" start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="obstacle5_r" valueReference="214" causality="parameter" variability="tunable" description="obstacle 5 radius (&gt; 0 when active)">
      <Real unit="m" start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="obstacle6_x" valueReference="215" causality="parameter" variability="tunable" description="obstacle 6 centre x">
      <Real unit="m" start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="obstacle6_y" valueReference="216" causality="parameter" variability="tunable" description="obstacle 6 centre y">
      <Real unit="m" start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="obstacle6_r" valueReference="217" causality="parameter" variability="tunable" description="obstacle 6 radius (&gt; 0 when active)">
      <Real unit="m" start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="obstacle7_x" valueReference="218" causality="parameter" variability="tunable" description="obstacle 7 centre x">
      <Real unit="m" start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="obstacle7_y" valueReference="219" causality="parameter" variability="tunable" description="obstacle 7 centre y">
      <Real unit="m" start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="obstacle7_r" valueReference="220" causality="parameter" variability="tunable" description="obstacle 7 radius (&gt; 0 when active)">
      <Real unit="m" start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="obstacle8_x" valueReference="221" causality="parameter" variability="tunable" description="obstacle 8 centre x">
      <Real unit="m" start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="obstacle8_y" valueReference="222" causality="parameter" variability="tunable" description="obstacle 8 centre y">
      <Real unit="m" start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="obstacle8_r" valueReference="223" causality="parameter" variability="tunable" description="obstacle 8 radius (&gt; 0 when active)">
      <Real unit="m" start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="approach" valueReference="1" causality="parameter" variability="fixed" description="0 = A (long horizon), 1 = B (terminal region |e_N|^2 &lt;= epsilon)">
      <Integer start="0"/>
    </ScalarVariable>
    <ScalarVariable name="horizon" valueReference="2" causality="parameter" variability="fixed" description="prediction horizon N &gt;= 1">
      <Integer start="20"/>
    </ScalarVariable>
    <ScalarVariable name="integrator" valueReference="3" causality="parameter" variability="fixed" description="prediction model: 0 = forward Euler (paper), 1 = RK4">
      <Integer start="0"/>
    </ScalarVariable>
    <ScalarVariable name="convention" valueReference="4" causality="parameter" variability="fixed" description="angle convention: 0 = absolute (paper), 1 = relative (joint)">
      <Integer start="0"/>
    </ScalarVariable>
    <ScalarVariable name="obstacle_count" valueReference="5" causality="parameter" variability="fixed" description="number of active obstacles, 0 to 8">
      <Integer start="1"/>
    </ScalarVariable>
    <ScalarVariable name="mode" valueReference="6" causality="parameter" variability="fixed" description="0 = SQP to tolerance, 1 = real-time iteration (one QP per step)">
      <Integer start="0"/>
    </ScalarVariable>
    <ScalarVariable name="max_iterations" valueReference="7" causality="parameter" variability="tunable" description="SQP iteration limit per step (status 1 when hit)">
      <Integer start="100"/>
    </ScalarVariable>
    <ScalarVariable name="qp_solver" valueReference="8" causality="parameter" variability="fixed" description="QP solver of the SQP: 0 = auto (the Riccati interior-point solver, Clarabel for the QPs it fails on or, with B's cone, needs more than 50 iterations for), 1 = Clarabel, 2 = Riccati alone">
      <Integer start="0"/>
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
    </Outputs>
    <InitialUnknowns>
      <Unknown index="5"/>
      <Unknown index="6"/>
      <Unknown index="7"/>
      <Unknown index="8"/>
      <Unknown index="9"/>
      <Unknown index="10"/>
      <Unknown index="11"/>
      <Unknown index="12"/>
      <Unknown index="13"/>
      <Unknown index="14"/>
    </InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
