"""
auv_dive_core: what every layer of auv_dive shares (numpy at most, no ROS).

Modules: ``backend`` (scalar and batch array backends the laws and models are written
in), ``errors`` (configuration error type), ``yaml_file`` (reading YAML files with
errors that name the file), ``paths`` (finding the package's config files).
"""

__all__ = ['backend', 'errors', 'paths', 'yaml_file']
