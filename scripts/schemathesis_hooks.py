"""schemathesis hooks for scripts/contract.sh: tus PATCH bodies are raw bytes."""
import schemathesis

schemathesis.serializer.alias("application/offset+octet-stream", "application/octet-stream")
