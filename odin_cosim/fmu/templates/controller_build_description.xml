<?xml version="1.0" encoding="UTF-8"?>
<fmiBuildDescription fmiVersion="3.0">
  <BuildConfiguration modelIdentifier="{{ model_identifier }}" description="{{ description }}">
    <SourceFileSet language="C99" compilerOptions="{{ compiler_options }}">
{% for name in sources %}
      <SourceFile name="{{ name }}" />
{% endfor %}
    </SourceFileSet>
{% for lib in libraries %}
    <Library name="{{ lib.name }}"{% if lib.version %} version="{{ lib.version }}"{% endif %} external="{{ lib.external }}" description="{{ lib.description }}" />
{% endfor %}
  </BuildConfiguration>
</fmiBuildDescription>
