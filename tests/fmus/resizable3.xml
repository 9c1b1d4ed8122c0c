<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="3.0" modelName="resizable3" instantiationToken="{resizable-3-0000-0000-00000000003}" description="arrays sized by a structural parameter (tests/fmus/resizable3.c)" variableNamingConvention="structured">
  <CoSimulation modelIdentifier="resizable3" canHandleVariableCommunicationStepSize="true" hasEventMode="false"/>
  <DefaultExperiment startTime="0" stopTime="1" stepSize="0.01"/>
  <ModelVariables>
    <Float64 name="time" valueReference="0" causality="independent" variability="continuous"/>
    <UInt64 name="n" valueReference="1" causality="structuralParameter" variability="fixed" start="3" min="1" max="8"/>
    <Float64 name="gain" valueReference="2" causality="parameter" variability="fixed" start="1 2 3">
      <Dimension valueReference="1"/>
    </Float64>
    <Float64 name="u" valueReference="3" causality="input" variability="continuous" start="0 0 0">
      <Dimension valueReference="1"/>
    </Float64>
    <Float64 name="y" valueReference="4" causality="output" variability="continuous" initial="calculated">
      <Dimension valueReference="1"/>
    </Float64>
  </ModelVariables>
  <ModelStructure>
    <Output valueReference="4" dependencies=""/>
    <InitialUnknown valueReference="4"/>
  </ModelStructure>
</fmiModelDescription>
