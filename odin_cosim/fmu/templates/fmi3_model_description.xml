{% import "common.xml" as common %}
<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="3.0" {{ common.model_attributes(m) }}>
{% macro capabilities() -%}
modelIdentifier="{{ m.model_identifier }}" needsExecutionTool="false" canBeInstantiatedOnlyOncePerProcess="false" canGetAndSetFMUState="true" canSerializeFMUState="true" providesDirectionalDerivatives="true" providesAdjointDerivatives="true" providesPerElementDependencies="false"
{%- endmacro %}
  <ModelExchange {{ capabilities() }} needsCompletedIntegratorStep="false" providesEvaluateDiscreteStates="false" />
  <CoSimulation {{ capabilities() }} canHandleVariableCommunicationStepSize="true" maxOutputDerivativeOrder="0" providesIntermediateUpdate="false" mightReturnEarlyFromDoStep="false" canReturnEarlyAfterIntermediateUpdate="false" hasEventMode="false" providesEvaluateDiscreteStates="false" />
{{ common.units_to_experiment(m) }}  <ModelVariables>
{% for v in m.variables %}
    <Float64 {{ common.variable_attributes(v) }} {{ common.real_attributes(v) }} />
{% endfor %}
  </ModelVariables>
  <ModelStructure>
{% for entry in m.outputs %}
    {{ common.dependency("Output", "valueReference", entry, "constant") }}
{% endfor %}
{% for entry in m.derivatives %}
    {{ common.dependency("ContinuousStateDerivative", "valueReference", entry, "dependent") }}
{% endfor %}
{% for entry in m.initial_unknowns %}
    {{ common.dependency("InitialUnknown", "valueReference", entry, "dependent") }}
{% endfor %}
  </ModelStructure>
</fmiModelDescription>
