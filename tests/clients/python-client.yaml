# openapi-python-client settings (tests/clients.rs). The document declares
# PNG frames and tus PATCH bodies with their real media types; the generator
# only knows application/octet-stream for bytes, so map them to it.
project_name_override: vsynth-client
package_name_override: vsynth_client
content_type_overrides:
  image/png: application/octet-stream
  application/offset+octet-stream: application/octet-stream
