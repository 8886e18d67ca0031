"""The bundled demo: scripted PiPER seed demos, a tiny random Cosmos model, the full pipeline."""
