{% import "common.xml" as common %}
<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" {{ common.model_attributes(m) }} numberOfEventIndicators="0">
{% macro capabilities() -%}
modelIdentifier="{{ m.model_identifier }}" needsExecutionTool="false" canBeInstantiatedOnlyOncePerProcess="false" canNotUseMemoryManagementFunctions="false" canGetAndSetFMUstate="true" canSerializeFMUstate="true" providesDirectionalDerivative="true"
{%- endmacro %}
{% macro source_files() %}
    <SourceFiles>
{% for name in m.sources %}
      <File name="{{ name }}" />
{% endfor %}
    </SourceFiles>
{% endmacro %}
  <ModelExchange {{ capabilities() }} completedIntegratorStepNotNeeded="true">
{{ source_files() }}  </ModelExchange>
  <CoSimulation {{ capabilities() }} canHandleVariableCommunicationStepSize="true" canInterpolateInputs="false" maxOutputDerivativeOrder="0" canRunAsynchronuously="false">
{{ source_files() }}  </CoSimulation>
{{ common.units_to_experiment(m) }}  <ModelVariables>
{% for v in m.variables %}
    <ScalarVariable {{ common.variable_attributes(v) }}>
      <Real {{ common.real_attributes(v) }} />
    </ScalarVariable>
{% endfor %}
  </ModelVariables>
  <ModelStructure>
    <Outputs>
{% for entry in m.outputs %}
      {{ common.dependency("Unknown", "index", entry, "constant") }}
{% endfor %}
    </Outputs>
    <Derivatives>
{% for entry in m.derivatives %}
      {{ common.dependency("Unknown", "index", entry, "dependent") }}
{% endfor %}
    </Derivatives>
    <InitialUnknowns>
{% for entry in m.initial_unknowns %}
      {{ common.dependency("Unknown", "index", entry, "dependent") }}
{% endfor %}
    </InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
