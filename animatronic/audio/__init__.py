"""Audio: reading files, features, mouth classes and gesture generators."""
