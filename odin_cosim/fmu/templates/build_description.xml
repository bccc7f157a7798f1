<?xml version="1.0" encoding="UTF-8"?>
<fmiBuildDescription fmiVersion="3.0">
  <BuildConfiguration modelIdentifier="{{ model_identifier }}">
    <SourceFileSet language="C99">
{% for name in sources %}
      <SourceFile name="{{ name }}" />
{% endfor %}
    </SourceFileSet>
    <Library name="m" external="true" description="the C math library (-lm)" />
  </BuildConfiguration>
</fmiBuildDescription>
