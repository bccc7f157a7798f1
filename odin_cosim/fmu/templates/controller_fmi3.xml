{% import "controller_common.xml" as common %}
<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="3.0" {{ common.model_attributes(m) }}>
  <CoSimulation modelIdentifier="{{ m.model_identifier }}" needsExecutionTool="false" canBeInstantiatedOnlyOncePerProcess="false" canGetAndSetFMUState="false" canSerializeFMUState="false" providesDirectionalDerivatives="false" providesAdjointDerivatives="false" providesPerElementDependencies="false" canHandleVariableCommunicationStepSize="true" maxOutputDerivativeOrder="0" providesIntermediateUpdate="false" mightReturnEarlyFromDoStep="false" canReturnEarlyAfterIntermediateUpdate="false" hasEventMode="false" providesEvaluateDiscreteStates="false" />
{{ common.units_to_experiment(m) }}  <ModelVariables>
{% for v in m.variables %}
    <{{ v.type }} {{ common.variable_attributes(v) }} {{ common.value_attributes(v) }} />
{% endfor %}
  </ModelVariables>
  <ModelStructure>
{% for vr in m.outputs %}
    <Output valueReference="{{ vr }}" dependencies="" />
{% endfor %}
  </ModelStructure>
</fmiModelDescription>
