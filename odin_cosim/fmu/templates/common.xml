{#- The parts of modelDescription.xml that FMI 2.0 and 3.0 share (imported by fmi2/fmi3_model_description.xml). -#}
{% macro model_attributes(m) -%}
modelName="{{ m.model_identifier }}" {{ m.token_attribute }}="{{ m.token }}" description="ODIN spherical underwater vehicle: 6-DOF rigid body with added mass, damping, restoring forces, 8 saturated thrusters and an ocean current (CasADi-generated equations)" author="odin-cosim" version="{{ m.version }}" generationTool="odin-cosim {{ m.version }} (CasADi {{ m.casadi_version }})" variableNamingConvention="structured"
{%- endmacro %}
{% macro units_to_experiment(m) %}
  <UnitDefinitions>
{% for unit in m.units %}
    <Unit name="{{ unit.name }}">
      <BaseUnit{% for base, exponent in unit.base %} {{ base }}="{{ exponent }}"{% endfor %} />
    </Unit>
{% endfor %}
  </UnitDefinitions>
  <LogCategories>
    <Category name="logStatusError" description="Errors: always reported" />
    <Category name="logStatusWarning" description="Discarded calls (unsupported status kinds)" />
    <Category name="logCalls" description="Calls of the main FMI functions, with their arguments" />
  </LogCategories>
  <DefaultExperiment startTime="0.0" stopTime="10.0" stepSize="0.01" />
{% endmacro %}
{% macro variable_attributes(v) -%}
name="{{ v.name }}" valueReference="{{ v.vr }}" description="{{ v.description }}" causality="{{ v.causality }}" variability="{{ v.variability }}"{% if v.initial is not none %} initial="{{ v.initial }}"{% endif %}
{%- endmacro %}
{% macro real_attributes(v) -%}
unit="{{ v.unit }}"{% if v.start is not none %} start="{{ v.start }}"{% endif %}{% if v.minimum is not none %} min="{{ v.minimum }}"{% endif %}{% if v.derivative is not none %} derivative="{{ v.derivative }}"{% endif %}
{%- endmacro %}
{% macro dependency(tag, key, entry, kind) -%}
<{{ tag }} {{ key }}="{{ entry.ref }}" dependencies="{{ entry.deps | join(' ') }}" dependenciesKind="{{ ([kind] * entry.deps | length) | join(' ') }}" />
{%- endmacro %}
