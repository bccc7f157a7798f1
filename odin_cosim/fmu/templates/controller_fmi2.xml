{% import "controller_common.xml" as common %}
<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" {{ common.model_attributes(m) }} numberOfEventIndicators="0">
  <CoSimulation modelIdentifier="{{ m.model_identifier }}" needsExecutionTool="false" canHandleVariableCommunicationStepSize="true" canInterpolateInputs="false" maxOutputDerivativeOrder="0" canRunAsynchronuously="false" canBeInstantiatedOnlyOncePerProcess="false" canNotUseMemoryManagementFunctions="true" canGetAndSetFMUstate="false" canSerializeFMUstate="false" providesDirectionalDerivative="false">
    <SourceFiles>
{% for name in m.sources %}
      <File name="{{ name }}" />
{% endfor %}
    </SourceFiles>
  </CoSimulation>
{{ common.units_to_experiment(m) }}  <ModelVariables>
{% for v in m.variables %}
    <ScalarVariable {{ common.variable_attributes(v) }}>
      <{{ v.type }} {{ common.value_attributes(v) }} />
    </ScalarVariable>
{% endfor %}
  </ModelVariables>
  <ModelStructure>
    <Outputs>
{% for index in m.outputs %}
      <Unknown index="{{ index }}" dependencies="" />
{% endfor %}
    </Outputs>
  </ModelStructure>
</fmiModelDescription>
