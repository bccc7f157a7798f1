{#- The parts of the controller FMU's modelDescription.xml that FMI 2.0 and 3.0 share (imported by controller_fmi2/3.xml). -#}
{% macro model_attributes(m) -%}
modelName="{{ m.model_identifier }}" {{ m.token_attribute }}="{{ m.token }}" description="{{ m.description }}" author="odin-cosim" version="{{ m.version }}" generationTool="odin-cosim {{ m.version }} (CasADi {{ m.casadi_version }}, HPIPM)" license="{{ m.license }}" copyright="{{ m.copyright }}" variableNamingConvention="structured"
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
    <Category name="logStatusWarning" description="Warnings: obstacles beyond the compiled slots or constraints" />
    <Category name="logCalls" description="Calls of the main FMI functions, with their arguments" />
    <Category name="logUpdates" description="Each control update: its status, failure reason, iterations and time" />
  </LogCategories>
  <DefaultExperiment startTime="0.0" stopTime="{{ m.stop_time }}" stepSize="{{ m.step_size }}" />
{% endmacro %}
{% macro variable_attributes(v) -%}
name="{{ v.name }}" valueReference="{{ v.vr }}" description="{{ v.description }}" causality="{{ v.causality }}" variability="{{ v.variability }}"{% if v.initial is not none %} initial="{{ v.initial }}"{% endif %}
{%- endmacro %}
{% macro value_attributes(v) -%}
{% if v.unit is not none %}unit="{{ v.unit }}"{% endif %}{% if v.start is not none %}{% if v.unit is not none %} {% endif %}start="{{ v.start }}"{% endif %}
{%- endmacro %}
