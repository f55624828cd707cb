<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription
  fmiVersion="2.0"
  modelName="nfblocks_arm2"
  guid="{5f0c2a8e-7b1d-4e3a-9c6f-2d8b4a1e0c73}"
  description="Planar two-link elbow arm (Theodoridis et al., IJRA 2011, section 6): tau = M(q) ddq + Vm(q,dq) dq + G(q) + tau_d. Co-Simulation: fixed-step RK4, n = ceil(H/h_max) internal steps of H/n, inputs held over the step."
  generationTool="nfblocks (hand-written C)"
  variableNamingConvention="structured"
  numberOfEventIndicators="0">

  <ModelExchange
    modelIdentifier="nfblocks_arm2"
    needsExecutionTool="false"
    completedIntegratorStepNotNeeded="true"
    canBeInstantiatedOnlyOncePerProcess="false"
    canNotUseMemoryManagementFunctions="false"
    canGetAndSetFMUstate="true"
    canSerializeFMUstate="false"
    providesDirectionalDerivative="true">
    <SourceFiles>
      <File name="nfblocks_arm2.c"/>
    </SourceFiles>
  </ModelExchange>

  <CoSimulation
    modelIdentifier="nfblocks_arm2"
    needsExecutionTool="false"
    canHandleVariableCommunicationStepSize="true"
    canInterpolateInputs="false"
    maxOutputDerivativeOrder="0"
    canRunAsynchronuously="false"
    canBeInstantiatedOnlyOncePerProcess="false"
    canNotUseMemoryManagementFunctions="false"
    canGetAndSetFMUstate="true"
    canSerializeFMUstate="false"
    providesDirectionalDerivative="true">
    <SourceFiles>
      <File name="nfblocks_arm2.c"/>
    </SourceFiles>
  </CoSimulation>

  <UnitDefinitions>
    <Unit name="rad"/>
    <Unit name="rad/s">
      <BaseUnit s="-1"/>
    </Unit>
    <Unit name="rad/s2">
      <BaseUnit s="-2"/>
    </Unit>
    <Unit name="N.m">
      <BaseUnit kg="1" m="2" s="-2"/>
    </Unit>
    <Unit name="kg">
      <BaseUnit kg="1"/>
    </Unit>
    <Unit name="m">
      <BaseUnit m="1"/>
    </Unit>
    <Unit name="m/s2">
      <BaseUnit m="1" s="-2"/>
    </Unit>
    <Unit name="s">
      <BaseUnit s="1"/>
    </Unit>
  </UnitDefinitions>

  <DefaultExperiment startTime="0" stopTime="10" stepSize="1e-3"/>

  <ModelVariables>
    <!-- index 1 --><ScalarVariable name="q1" valueReference="0" causality="output" variability="continuous" initial="exact" description="joint 1 angle (from the horizontal)"><Real unit="rad" start="0"/></ScalarVariable>
    <!-- index 2 --><ScalarVariable name="q2" valueReference="1" causality="output" variability="continuous" initial="exact" description="joint 2 angle (relative to link 1)"><Real unit="rad" start="0"/></ScalarVariable>
    <!-- index 3 --><ScalarVariable name="dq1" valueReference="2" causality="output" variability="continuous" initial="exact" description="joint 1 velocity"><Real unit="rad/s" start="0"/></ScalarVariable>
    <!-- index 4 --><ScalarVariable name="dq2" valueReference="3" causality="output" variability="continuous" initial="exact" description="joint 2 velocity"><Real unit="rad/s" start="0"/></ScalarVariable>
    <!-- index 5 --><ScalarVariable name="der(q1)" valueReference="4" causality="local" variability="continuous" initial="calculated"><Real unit="rad/s" derivative="1"/></ScalarVariable>
    <!-- index 6 --><ScalarVariable name="der(q2)" valueReference="5" causality="local" variability="continuous" initial="calculated"><Real unit="rad/s" derivative="2"/></ScalarVariable>
    <!-- index 7 --><ScalarVariable name="der(dq1)" valueReference="6" causality="local" variability="continuous" initial="calculated"><Real unit="rad/s2" derivative="3"/></ScalarVariable>
    <!-- index 8 --><ScalarVariable name="der(dq2)" valueReference="7" causality="local" variability="continuous" initial="calculated"><Real unit="rad/s2" derivative="4"/></ScalarVariable>
    <!-- index 9 --><ScalarVariable name="tau1" valueReference="8" causality="input" variability="continuous" description="joint 1 actuator torque"><Real unit="N.m" start="0"/></ScalarVariable>
    <!-- index 10 --><ScalarVariable name="tau2" valueReference="9" causality="input" variability="continuous" description="joint 2 actuator torque"><Real unit="N.m" start="0"/></ScalarVariable>
    <!-- index 11 --><ScalarVariable name="tau_d1" valueReference="10" causality="input" variability="continuous" description="joint 1 disturbance torque (opposes tau)"><Real unit="N.m" start="0"/></ScalarVariable>
    <!-- index 12 --><ScalarVariable name="tau_d2" valueReference="11" causality="input" variability="continuous" description="joint 2 disturbance torque (opposes tau)"><Real unit="N.m" start="0"/></ScalarVariable>
    <!-- index 13 --><ScalarVariable name="m1" valueReference="12" causality="parameter" variability="fixed" initial="exact" description="point mass at the tip of link 1"><Real unit="kg" start="1"/></ScalarVariable>
    <!-- index 14 --><ScalarVariable name="m2" valueReference="13" causality="parameter" variability="tunable" initial="exact" description="point mass at the tip of link 2 (payload); tunable: may also be set in Event Mode (ME) or between fmi2DoStep calls (CS)"><Real unit="kg" start="1"/></ScalarVariable>
    <!-- index 15 --><ScalarVariable name="a1" valueReference="14" causality="parameter" variability="fixed" initial="exact" description="length of link 1"><Real unit="m" start="1"/></ScalarVariable>
    <!-- index 16 --><ScalarVariable name="a2" valueReference="15" causality="parameter" variability="fixed" initial="exact" description="length of link 2"><Real unit="m" start="1"/></ScalarVariable>
    <!-- index 17 --><ScalarVariable name="g" valueReference="16" causality="parameter" variability="fixed" initial="exact" description="gravitational acceleration"><Real unit="m/s2" start="9.8"/></ScalarVariable>
    <!-- index 18 --><ScalarVariable name="h_max" valueReference="17" causality="parameter" variability="fixed" initial="exact" description="Co-Simulation: upper bound of the internal RK4 step (n = ceil(H/h_max) steps of H/n per doStep)"><Real unit="s" start="0.001"/></ScalarVariable>
  </ModelVariables>

  <ModelStructure>
    <Outputs>
      <Unknown index="1" dependencies="1" dependenciesKind="constant"/>
      <Unknown index="2" dependencies="2" dependenciesKind="constant"/>
      <Unknown index="3" dependencies="3" dependenciesKind="constant"/>
      <Unknown index="4" dependencies="4" dependenciesKind="constant"/>
    </Outputs>
    <Derivatives>
      <Unknown index="5" dependencies="3" dependenciesKind="constant"/>
      <Unknown index="6" dependencies="4" dependenciesKind="constant"/>
      <Unknown index="7" dependencies="1 2 3 4 9 10 11 12" dependenciesKind="dependent dependent dependent dependent dependent dependent dependent dependent"/>
      <Unknown index="8" dependencies="1 2 3 4 9 10 11 12" dependenciesKind="dependent dependent dependent dependent dependent dependent dependent dependent"/>
    </Derivatives>
    <InitialUnknowns>
      <Unknown index="5" dependencies="3" dependenciesKind="constant"/>
      <Unknown index="6" dependencies="4" dependenciesKind="constant"/>
      <Unknown index="7" dependencies="1 2 3 4 9 10 11 12 13 14 15 16 17"/>
      <Unknown index="8" dependencies="1 2 3 4 9 10 11 12 13 14 15 16 17"/>
    </InitialUnknowns>
  </ModelStructure>

</fmiModelDescription>
