"""The shipped configs, installed as the package ``coiler._configs`` (see pyproject.toml) so that
`coiler.core.config.config_root` finds them with importlib.resources in editable and wheel installs alike."""
