"""HTTP and websocket routes: pages (landing, lab), the REST API, the live relay, health."""
