<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription
  fmiVersion="2.0"
  modelName="$model_name"
  guid="$guid"
  description="$description"
  generationTool="hsv-casadi $version (CasADi $casadi_version)"
  variableNamingConvention="flat"
  numberOfEventIndicators="0">
  <CoSimulation
    modelIdentifier="$model_identifier"
    needsExecutionTool="false"
    canHandleVariableCommunicationStepSize="true"
    canInterpolateInputs="false"
    maxOutputDerivativeOrder="0"
    canRunAsynchronuously="false"
    canBeInstantiatedOnlyOncePerProcess="false"
    canNotUseMemoryManagementFunctions="false"
    canGetAndSetFMUstate="false"
    canSerializeFMUstate="false"
    providesDirectionalDerivative="false">
    <SourceFiles>
$source_files
    </SourceFiles>
  </CoSimulation>
  <UnitDefinitions>
$units
  </UnitDefinitions>
  <LogCategories>
    <Category name="logStatusError" description="errors: bad calls, a step size that is not a multiple of the controller period, a non-finite state"/>
    <Category name="logAll" description="everything else"/>
  </LogCategories>
  <DefaultExperiment startTime="0.0" stopTime="$stop_time" stepSize="$step_size"/>
  <ModelVariables>
$variables
  </ModelVariables>
  <ModelStructure>
    <Outputs>
$outputs
    </Outputs>
    <InitialUnknowns>
$outputs
    </InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
